apiVersion: v1
kind: Service
metadata:
  name: hanabi-learner
spec:
  selector:
    app.kubernetes.io/name: hanabi-learner
  ports:
    - name: grpc
      port: 7200
      targetPort: grpc
    - name: https
      port: 7280
      targetPort: https
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: hanabi-learner
spec:
  serviceName: hanabi-learner
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: hanabi-learner
  template:
    metadata:
      labels:
        app.kubernetes.io/name: hanabi-learner
      # /metrics is HTTPS with a bearer token: the scrape job needs tls_config.ca_file (ca.pem)
      # and authorization.credentials_file (viewer.token).
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/scheme: https
        prometheus.io/port: "7280"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      # It finishes the update in flight, then writes its checkpoint.
      terminationGracePeriodSeconds: 120
      containers:
        - name: learner
          image: hanabi-sad:latest
          command: ["deploy/run_learner.sh"]
          args: ["--config=/config/run.textproto", "--secrets=/secrets"]
          ports:
            - name: grpc
              containerPort: 7200
            - name: https
              containerPort: 7280
          # health_probe waits up to --timeout_s for the answer; each probe's timeoutSeconds
          # (Kubernetes' default: 1 s) covers that and the process start.
          readinessProbe:
            exec:
              command: ["build/common/rpc/health_probe", "--address=127.0.0.1:7200", "--secrets=/secrets",
                        "--timeout_s=5"]
            timeoutSeconds: 10
            periodSeconds: 10
          livenessProbe:
            exec:
              command: ["build/common/rpc/health_probe", "--address=127.0.0.1:7200", "--secrets=/secrets",
                        "--timeout_s=5"]
            timeoutSeconds: 10
            initialDelaySeconds: 30
            periodSeconds: 30
            failureThreshold: 4
          resources:
            requests:
              cpu: "4"
              memory: 8Gi
          volumeMounts:
            - name: config
              mountPath: /config
              readOnly: true
            - name: secrets
              mountPath: /secrets
              readOnly: true
            - name: data
              mountPath: /data/learner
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
