# Voluntary disruptions (node drains, cluster upgrades) take down at most one
# server pod at a time; with the HPA's minimum of 2 one always keeps serving.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: isoslice
  labels:
    app.kubernetes.io/name: isoslice
    app.kubernetes.io/component: server
spec:
  maxUnavailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: isoslice
      app.kubernetes.io/component: server
