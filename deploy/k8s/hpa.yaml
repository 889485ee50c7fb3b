# Scales the server on CPU (needs metrics-server). Utilization is relative to
# the request (1 CPU); each pod may burst to its 2-CPU limit.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: isoslice
  labels:
    app.kubernetes.io/name: isoslice
    app.kubernetes.io/component: server
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: isoslice
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleUp:
      stabilizationWindowSeconds: 0
      policies:
        - type: Pods
          value: 2
          periodSeconds: 30
    scaleDown:
      # Slow to scale down: each removed pod drains for up to 20 s, and clients
      # move over only as connections age out (--max_connection_age_seconds).
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 60
