# Actors: scale with `kubectl scale deployment/hanabi-actor --replicas=N` (and actor.num_actors
# in run.textproto to match). Each leases an exploration slot from the learner and gets the run
# config from it, so it needs only the two addresses, the CA and its token. It serves no port,
# so it has no probe; the Deployment restarts one that exits with an error.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: hanabi-actor
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: hanabi-actor
  template:
    metadata:
      labels:
        app.kubernetes.io/name: hanabi-actor
    spec:
      securityContext:
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      # It sends the episodes it holds before exiting.
      terminationGracePeriodSeconds: 30
      containers:
        - name: actor
          image: hanabi-sad:latest
          command: ["deploy/run_actor.sh"]
          args: ["--learner=hanabi-learner:7200", "--replay=hanabi-replay:7100",
                 "--secrets=/secrets"]
          resources:
            requests:
              cpu: "4"
              memory: 4Gi
          volumeMounts:
            - name: secrets
              mountPath: /secrets
              readOnly: true
      volumes:
        - name: secrets
          secret:
            secretName: hanabi-actor-secrets
            defaultMode: 0440
