apiVersion: v1
kind: Service
metadata:
  name: hanabi-replay
spec:
  selector:
    app.kubernetes.io/name: hanabi-replay
  ports:
    - name: grpc
      port: 7100
      targetPort: grpc
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: hanabi-replay
spec:
  serviceName: hanabi-replay
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: hanabi-replay
  template:
    metadata:
      labels:
        app.kubernetes.io/name: hanabi-replay
    spec:
      # The image's user (uid and gid 10001) reads the secrets through the group.
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      # The final checkpoint writes and fsyncs every stored episode (over a gigabyte at 2^17).
      terminationGracePeriodSeconds: 300
      containers:
        - name: replay
          image: hanabi-sad:latest
          command: ["deploy/run_replay_server.sh"]
          args: ["--config=/config/run.textproto", "--secrets=/secrets"]
          ports:
            - name: grpc
              containerPort: 7100
          # Kubernetes' own gRPC probes cannot speak TLS; health_probe asks the standard
          # grpc.health.v1 service over TLS. Restoring a large checkpoint takes minutes.
          # health_probe waits up to --timeout_s for the answer; each probe's timeoutSeconds
          # (Kubernetes' default: 1 s) covers that and the process start.
          startupProbe:
            exec:
              command: ["build/common/rpc/health_probe", "--address=127.0.0.1:7100", "--secrets=/secrets",
                        "--timeout_s=5"]
            timeoutSeconds: 10
            periodSeconds: 10
            failureThreshold: 60
          readinessProbe:
            exec:
              command: ["build/common/rpc/health_probe", "--address=127.0.0.1:7100", "--secrets=/secrets",
                        "--timeout_s=5"]
            timeoutSeconds: 10
            periodSeconds: 10
          livenessProbe:
            exec:
              command: ["build/common/rpc/health_probe", "--address=127.0.0.1:7100", "--secrets=/secrets",
                        "--timeout_s=5"]
            timeoutSeconds: 10
            periodSeconds: 30
            failureThreshold: 4
          resources:
            requests:
              cpu: "1"
              memory: 8Gi
          volumeMounts:
            - name: config
              mountPath: /config
              readOnly: true
            - name: secrets
              mountPath: /secrets
              readOnly: true
            - name: data
              mountPath: /data/replay
      volumes:
        - name: config
          configMap:
            name: hanabi-config
        - name: secrets
          secret:
            secretName: hanabi-server-secrets
            defaultMode: 0440
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 20Gi
