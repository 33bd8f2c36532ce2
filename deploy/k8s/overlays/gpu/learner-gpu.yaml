apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: hanabi-learner
spec:
  template:
    spec:
      containers:
        - name: learner
          args: ["--config=/config/run.textproto", "--secrets=/secrets",
                 "--set=learner.device=cuda"]
          resources:
            limits:
              nvidia.com/gpu: 1
