# A hanabi-sad run on Kubernetes: the replay server and the learner as StatefulSets with
# persistent volumes, the actors as a Deployment whose replicas scale, TLS and tokens on
# every connection. Render or apply from the repository root:
#
#   deploy/make_certs.sh deploy/k8s/base/secrets --in_build_context
#                                                      # once: CA, certificate, tokens
#   kubectl kustomize deploy/k8s/base                  # look
#   kubectl apply -k deploy/k8s/base                   # run (overlays/gpu: the learner on a GPU)
#
# The image is hanabi-sad:latest from deploy/docker/Dockerfile; push it to your registry and
# name it in an overlay (`images:`). The run config is run.textproto (a ConfigMap read by the
# replay server and the learner; actors fetch it from the learner). Its actor.num_actors is the
# number of exploration slots the actors lease: keep it equal to the actor Deployment's
# replicas (actors beyond it wait for a free slot).
namespace: hanabi
commonLabels:
  app.kubernetes.io/part-of: hanabi-sad
resources:
  - namespace.yaml
  - replay.yaml
  - learner.yaml
  - actor.yaml
configMapGenerator:
  - name: hanabi-config
    files:
      - run.textproto
# From deploy/make_certs.sh. kustomize reads files only beside the kustomization, inside the
# repository and so inside deploy/docker/Dockerfile's build context: .dockerignore leaves this
# directory (and every *.key and *.token) out of images, which make_certs.sh checks before it
# writes here. The servers get the certificate, its key and the tokens they check;
# actors get only the CA and their own token. ca/ca.key, the CA's key, stays with whoever made the directory.
secretGenerator:
  - name: hanabi-server-secrets
    files:
      - secrets/ca.pem
      - secrets/server.pem
      - secrets/server.key
      - secrets/actor.token
      - secrets/learner.token
      - secrets/viewer.token
  - name: hanabi-actor-secrets
    files:
      - secrets/ca.pem
      - secrets/actor.token
