# Scales on CPU utilisation, the one signal every cluster's metrics-server provides without an
# adapter. It tracks load closely here: the forward pass is CPU-bound and uses every core the
# pod is given, so a busy replica sits near 100 % of its request and an idle one near 0.
#
# A better signal, where a Prometheus adapter is installed, is the queue: the server exports
# `mapmae_queue_size` (jobs waiting for the model) at /metrics. Queued jobs mean latency
# before CPU shows saturation; replace the metric below with
#   - type: Pods
#     pods:
#       metric:
#         name: mapmae_queue_size
#       target:
#         type: AverageValue
#         averageValue: "8"
# (about half a batch waiting per replica).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: mapmae
  labels:
    app.kubernetes.io/name: mapmae
    app.kubernetes.io/component: server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: mapmae
  minReplicas: 3
  maxReplicas: 12
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    # Load arrives in bursts of agents; wait before giving capacity back so a pause between
    # bursts does not shrink the pool just before the next one.
    scaleDown:
      stabilizationWindowSeconds: 300
