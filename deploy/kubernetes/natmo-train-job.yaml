# Distributed training: an Indexed Job trains one ensemble member per pod
# (natmo-train --member $JOB_COMPLETION_INDEX) from the shared data volume into the
# shared work volume; then the merge Job assembles the bundle into the model volume,
# where every natmo-server picks it up on its next scan.
#   kubectl apply -f natmo-train-job.yaml            (members, then)
#   kubectl wait --for=condition=complete job/natmo-train-members --timeout=2h
#   kubectl apply -f natmo-train-merge.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: natmo-train-members
spec:
  completionMode: Indexed
  completions: 26
  parallelism: 26
  backoffLimit: 52
  template:
    spec:
      restartPolicy: OnFailure
      securityContext: {runAsNonRoot: true, runAsUser: 999, fsGroup: 999}
      containers:
        - name: member
          image: natmo:0.1.0
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec /usr/local/bin/natmo-train --data /data --method hmm --seed 1 --model-version 2
              --name natmo-hmm-ensemble --member "$JOB_COMPLETION_INDEX"
              --out /work/member-"$JOB_COMPLETION_INDEX".natmo
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {cpu: "1", memory: 4Gi}
          volumeMounts:
            - {name: data, mountPath: /data, readOnly: true}
            - {name: work, mountPath: /work}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: natmo-training-data}
        - name: work
          persistentVolumeClaim: {claimName: natmo-training-work}
