# The server, three replicas to start with (the HorizontalPodAutoscaler takes over from there).
# The image is docker/Dockerfile's, tagged mapmae:0.1.0; push it to a registry the cluster can
# pull from and change `image` accordingly.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: mapmae
  labels:
    app.kubernetes.io/name: mapmae
    app.kubernetes.io/component: server
spec:
  replicas: 3
  selector:
    matchLabels:
      app.kubernetes.io/name: mapmae
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: mapmae
        app.kubernetes.io/component: server
    spec:
      automountServiceAccountToken: false
      # SIGTERM makes the server stop accepting, report not ready and answer every request it
      # has admitted. The longest such a request can take is the header read (10 s), body
      # read (30 s) and request deadline (30 s) of configmap.yaml, 70 s; with the 5 s preStop
      # pause below that is 75 s, and 80 s leaves a margin before the kubelet's SIGKILL.
      terminationGracePeriodSeconds: 80
      securityContext:
        runAsNonRoot: true
        # The `mapmae` user of docker/Dockerfile.
        runAsUser: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: mapmae
              app.kubernetes.io/component: server
      containers:
        - name: server
          image: mapmae:0.1.0
          imagePullPolicy: IfNotPresent
          ports:
            - name: http
              containerPort: 8080
          envFrom:
            - configMapRef:
                name: mapmae
          env:
            # Optional: without the Secret the API is open, as with no --api-key.
            - name: MAPMAE_API_KEY
              valueFrom:
                secretKeyRef:
                  name: mapmae-api-key
                  key: api-key
                  optional: true
          resources:
            # Measured with the default model on 2 cores: about 270 MiB resident under
            # closed-loop inpainting load; 1.19 GiB at worst, 1000 uncertainty agents against
            # the default admission limits. The request is the typical case with headroom, the
            # limit the worst case with 25 % to spare. CPU: a forward uses every core it gets,
            # so request and limit are equal and the autoscaler's utilisation is meaningful.
            requests:
              cpu: "2"
              memory: 384Mi
            limits:
              cpu: "2"
              memory: 1536Mi
          # The server binds only after loading and warming up the model, so until then
          # nothing answers; the startup probe gives it a minute before liveness counts.
          startupProbe:
            httpGet:
              path: /live
              port: http
            periodSeconds: 2
            failureThreshold: 30
          livenessProbe:
            httpGet:
              path: /live
              port: http
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /health
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          lifecycle:
            # Terminating pods leave the Service's endpoints at once, but kube-proxy and
            # ingresses learn it a few seconds later; the pause keeps the server accepting
            # until they have, so no new connection is refused.
            preStop:
              exec:
                command: ["sleep", "5"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            privileged: false
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            # The server writes no file; a writable /tmp is there for libraries that expect one.
            - name: tmp
              mountPath: /tmp
      volumes:
        - name: tmp
          emptyDir:
            medium: Memory
            sizeLimit: 64Mi
