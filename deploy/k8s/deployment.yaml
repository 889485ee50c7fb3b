# isoslice gRPC server. Apply with: kubectl apply -k deploy/k8s
# (or each file). Push the image built by deploy/build-image.sh to your
# registry and set `image:` accordingly. deploy/kube-test.sh plays this pod spec
# with `podman kube play` on one machine (1 replica, ports on 127.0.0.1).
#
# Shutdown timeline (must stay within terminationGracePeriodSeconds = 35):
#   preStop sleep 5 s  -> endpoints / DNS drop the pod; clients re-resolve
#   SIGTERM            -> health NOT_SERVING, new jobs refused, in-flight
#                         jobs drain for up to --drain_seconds = 20 s, exit 0
#   margin 10 s        -> then the kubelet would SIGKILL
apiVersion: apps/v1
kind: Deployment
metadata:
  name: isoslice
  labels:
    app.kubernetes.io/name: isoslice
    app.kubernetes.io/component: server
spec:
  replicas: 2                      # the HPA moves it between 2 and 10
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: isoslice
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: isoslice
        app.kubernetes.io/component: server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
        prometheus.io/path: /metrics
    spec:
      terminationGracePeriodSeconds: 35
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: isoslice
              app.kubernetes.io/component: server
      containers:
        - name: server
          image: localhost/isoslice:latest
          imagePullPolicy: IfNotPresent
          # The image's entrypoint is
          #   isoslice-server --listen=0.0.0.0:50051 --metrics_listen=0.0.0.0:9090
          # and these arguments follow it.
          args:
            - --workers=2                      # = the CPU limit
            - --max_concurrent_jobs=8          # beyond this: RESOURCE_EXHAUSTED
            - --drain_seconds=20               # see terminationGracePeriodSeconds
            # Closes each client connection (GOAWAY; calls on it get the grace
            # period to finish) every 2 minutes, so that clients re-resolve the
            # headless Service and spread onto pods added by the HPA or a rollout.
            - --max_connection_age_seconds=120
            - --max_connection_age_grace_seconds=30
            # Memory held by the server stays well inside the 4Gi limit:
            # input bytes in flight + the UploadMesh cache + the jobs' work.
            - --max_inflight_bytes=1073741824
            - --mesh_cache_bytes=536870912
          ports:
            - name: grpc
              containerPort: 50051
              protocol: TCP
            - name: metrics
              containerPort: 9090
              protocol: TCP
          resources:
            requests:
              cpu: "1"
              memory: 512Mi
            limits:
              cpu: "2"
              memory: 4Gi                    # headroom for large (~1M-face) jobs
          # Native gRPC probes (grpc.health.v1, overall service ""). The server
          # reports NOT_SERVING as soon as it starts draining, which takes the
          # pod out of the Service at once.
          startupProbe:
            grpc:
              port: 50051
            periodSeconds: 1
            failureThreshold: 30
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 1
          # Kubelets stop liveness probes once a pod terminates; on older
          # ones 3 x 10 s still outlasts the 20 s drain.
          livenessProbe:
            grpc:
              port: 50051
            periodSeconds: 10
            timeoutSeconds: 5
            failureThreshold: 3
          lifecycle:
            preStop:
              exec:
                command: ["/bin/sleep", "5"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: tmp
              mountPath: /tmp
          # TLS and a bearer token (optional): mount a Secret and add e.g.
          #   --tls_cert=/etc/isoslice/tls.crt --tls_key=/etc/isoslice/tls.key
          #   --auth_token_file=/etc/isoslice/token
          # The token leaves grpc.health.v1 open, so the probes keep working;
          # with TLS the kubelet's gRPC probe (plain text) does not, and an exec
          # probe running `isoslice health` with the CA would replace it.
      volumes:
        - name: tmp
          emptyDir:
            sizeLimit: 256Mi
