apiVersion: v1
kind: Service
metadata:
  name: mapmae
  labels:
    app.kubernetes.io/name: mapmae
    app.kubernetes.io/component: server
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: mapmae
    app.kubernetes.io/component: server
  ports:
    - name: http
      port: 80
      targetPort: http
