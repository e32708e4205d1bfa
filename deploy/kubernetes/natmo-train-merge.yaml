# Second step of distributed training: assemble the 26 member files into one bundle,
# written atomically into the model volume as models/<name>/<version>/model.natmo.
apiVersion: batch/v1
kind: Job
metadata:
  name: natmo-train-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: OnFailure
      securityContext: {runAsNonRoot: true, runAsUser: 999, fsGroup: 999}
      containers:
        - name: merge
          image: natmo:0.1.0
          command: ["/bin/sh", "-c"]
          args:
            - >-
              mkdir -p /models/natmo-hmm-ensemble/2 &&
              exec /usr/local/bin/natmo-train --data /data --out /models/natmo-hmm-ensemble/2/model.natmo
              merge /work/member-*.natmo
          volumeMounts:
            - {name: data, mountPath: /data, readOnly: true}
            - {name: work, mountPath: /work, readOnly: true}
            - {name: models, mountPath: /models}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: natmo-training-data}
        - name: work
          persistentVolumeClaim: {claimName: natmo-training-work}
        - name: models
          persistentVolumeClaim: {claimName: natmo-models}
