# The server's flags, as the MAPMAE_* variables it reads (`mapmae-server --help` lists them
# all). The API key is not here: it belongs in a Secret (see deployment.yaml).
apiVersion: v1
kind: ConfigMap
metadata:
  name: mapmae
  labels:
    app.kubernetes.io/name: mapmae
    app.kubernetes.io/component: server
data:
  # Inside the pod the server must listen on the pod's address; the Service decides exposure.
  MAPMAE_HOST: "0.0.0.0"
  MAPMAE_PORT: "8080"
  MAPMAE_MODEL: /opt/mapmae/weights/mapmae-small
  # One worker: a forward already uses every core the pod is given.
  MAPMAE_WORKERS: "1"
  MAPMAE_MAX_BATCH: "16"
  # The admission limits bound memory as well as latency: the 1536Mi limit in deployment.yaml
  # was measured at these values. Raise them only with the memory limit.
  MAPMAE_MAX_CONCURRENT: "128"
  MAPMAE_QUEUE_DEPTH: "64"
  MAPMAE_PAYLOAD_LIMIT: "8388608"
  MAPMAE_MAX_PIXELS: "16777216"
  MAPMAE_MAX_HEADER_BYTES: "65536"
  # MAPMAE_CORS_ORIGIN is left out: unset, the server sends no CORS headers, which is right for
  # a service called from robots and other servers rather than from browser pages.
  # These three bound how long an admitted request can live, hence the drain time that
  # terminationGracePeriodSeconds must cover.
  MAPMAE_HEADER_READ_TIMEOUT_MS: "10000"
  MAPMAE_BODY_READ_TIMEOUT_MS: "30000"
  MAPMAE_REQUEST_TIMEOUT_MS: "30000"
  MAPMAE_JSON_LOGS: "true"
