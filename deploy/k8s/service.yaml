# Headless Service: DNS returns one A record per ready pod, and gRPC clients
# balance over them themselves with the round_robin policy:
#   isoslice extract ... --server dns:///isoslice.NAMESPACE.svc.cluster.local:50051
# (a ClusterIP Service would pin each HTTP/2 connection, so all of a client's
# calls, to one pod). Pods that report NOT_SERVING drop out of the records.
apiVersion: v1
kind: Service
metadata:
  name: isoslice
  labels:
    app.kubernetes.io/name: isoslice
    app.kubernetes.io/component: server
spec:
  clusterIP: None
  publishNotReadyAddresses: false
  selector:
    app.kubernetes.io/name: isoslice
    app.kubernetes.io/component: server
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: kubernetes.io/h2c
    - name: metrics
      port: 9090
      targetPort: metrics
      protocol: TCP
      appProtocol: http
