#!/usr/bin/env bash
# Renders deploy/k8s (base and overlays/gpu) with `kubectl kustomize`, secrets made by
# deploy/make_certs.sh in a scratch copy, and checks the rendered objects: names, ports,
# probes, volumes, secrets (actors get only the CA and their token), the run config reaching
# the replay server and the learner (and its actor slots matching the actor replicas),
# Prometheus annotations, and the GPU overlay's request. The run config itself must start a
# replay server (it is validated whole).
#
#   tests/deploy/k8s_test.sh [REPO [BUILD_DIR]]
#
# Exits 77 (ctest: skipped) without kubectl or python3-yaml (deploy/setup.sh installs both).
set -euo pipefail
repo=${1:-$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)}
build_dir=${2:-$repo/build}
command -v kubectl >/dev/null || { echo "SKIP: no kubectl (kubernetes-client)"; exit 77; }
python3 -c 'import yaml' 2>/dev/null || { echo "SKIP: no python3-yaml"; exit 77; }
# shellcheck source=tests/deploy/poll.sh
source "$(dirname "${BASH_SOURCE[0]}")/poll.sh"
tmp=$(mktemp -d)
pid=
cleanup() { [[ -z $pid ]] || kill "$pid" 2>/dev/null || true; rm -rf "$tmp"; }
trap cleanup EXIT

cp -r "$repo/deploy/k8s" "$tmp/k8s"
rm -rf "$tmp/k8s/base/secrets"
"$repo/deploy/make_certs.sh" "$tmp/k8s/base/secrets" >/dev/null
kubectl kustomize "$tmp/k8s/base" >"$tmp/base.yaml" 2>"$tmp/base.err" ||
  { echo "FAIL: kubectl kustomize base: $(cat "$tmp/base.err")" >&2; exit 1; }
kubectl kustomize "$tmp/k8s/overlays/gpu" >"$tmp/gpu.yaml" 2>"$tmp/gpu.err" ||
  { echo "FAIL: kubectl kustomize overlays/gpu: $(cat "$tmp/gpu.err")" >&2; exit 1; }

python3 - "$tmp/base.yaml" "$tmp/gpu.yaml" "$tmp/k8s/base/secrets" "$repo" <<'EOF'
import base64, re, sys, yaml

base = [d for d in yaml.safe_load_all(open(sys.argv[1])) if d]
gpu = [d for d in yaml.safe_load_all(open(sys.argv[2])) if d]
secrets_dir = sys.argv[3]
failures = []
def check(ok, what):
    if not ok:
        failures.append(what)

def find(docs, kind, prefix):
    found = [d for d in docs if d["kind"] == kind and d["metadata"]["name"].startswith(prefix)]
    check(len(found) == 1, f"one {kind} named {prefix}*, found {len(found)}")
    return found[0] if found else {}

for d in base:
    if d["kind"] != "Namespace":
        check(d["metadata"].get("namespace") == "hanabi", f"{d['metadata']['name']} not in namespace hanabi")

config = find(base, "ConfigMap", "hanabi-config")
run = config.get("data", {}).get("run.textproto", "")
server_secret = find(base, "Secret", "hanabi-server-secrets")
actor_secret = find(base, "Secret", "hanabi-actor-secrets")
check(sorted(actor_secret.get("data", {})) == ["actor.token", "ca.pem"],
      f"the actors' secret holds {sorted(actor_secret.get('data', {}))}, want only ca.pem and actor.token")
check(sorted(server_secret.get("data", {})) ==
      ["actor.token", "ca.pem", "learner.token", "server.key", "server.pem", "viewer.token"],
      f"the servers' secret holds {sorted(server_secret.get('data', {}))}")
check("ca.key" not in server_secret.get("data", {}), "the CA key is in a Secret")
check(base64.b64decode(actor_secret.get("data", {}).get("actor.token", "")).decode().strip() ==
      open(f"{secrets_dir}/actor.token").read().strip(), "the actor token is not make_certs.sh's")

def pod(workload):
    return workload.get("spec", {}).get("template", {}).get("spec", {})

def container(workload):
    containers = pod(workload).get("containers", [])
    check(len(containers) == 1, f"{workload['metadata']['name']}: one container")
    return containers[0] if containers else {}

def volume_sources(workload):
    return {v["name"]: v for v in pod(workload).get("volumes", [])}

def mounts(c):
    return {m["mountPath"]: m["name"] for m in c.get("volumeMounts", [])}

for name, port, mount, command in (("hanabi-replay", 7100, "/data/replay", "deploy/run_replay_server.sh"),
                                   ("hanabi-learner", 7200, "/data/learner", "deploy/run_learner.sh")):
    sset = find(base, "StatefulSet", name)
    svc = find(base, "Service", name)
    c = container(sset)
    check(c.get("command") == [command], f"{name} runs {c.get('command')}")
    args = c.get("args", [])
    check("--config=/config/run.textproto" in args, f"{name}: the run config is not its --config")
    check("--secrets=/secrets" in args, f"{name}: no --secrets")
    m = mounts(c)
    vols = volume_sources(sset)
    check(vols.get(m.get("/config"), {}).get("configMap", {}).get("name", "").startswith("hanabi-config"),
          f"{name}: /config is not the run config's ConfigMap")
    check(vols.get(m.get("/secrets"), {}).get("secret", {}).get("secretName", "").startswith(
          "hanabi-server-secrets"), f"{name}: /secrets is not the servers' Secret")
    claims = [t["metadata"]["name"] for t in sset.get("spec", {}).get("volumeClaimTemplates", [])]
    check(m.get(mount) in claims, f"{name}: {mount} is not a persistent volume claim")
    ports = {p["containerPort"] for p in c.get("ports", [])}
    check(port in ports, f"{name}: container port {port} missing")
    check(port in {p["port"] for p in svc.get("spec", {}).get("ports", [])}, f"{name}: Service lacks {port}")
    check(svc.get("spec", {}).get("selector", {}).items() <=
          sset["spec"]["template"]["metadata"]["labels"].items(), f"{name}: Service selects no pod")
    for probe in ("readinessProbe", "livenessProbe"):
        cmd = c.get(probe, {}).get("exec", {}).get("command", [])
        check(cmd[:1] == ["build/common/rpc/health_probe"] and f"--address=127.0.0.1:{port}" in cmd
              and "--secrets=/secrets" in cmd, f"{name}: {probe} is not the TLS health probe: {cmd}")
    for probe in ("startupProbe", "readinessProbe", "livenessProbe"):
        if probe not in c:
            continue
        # The probe's timeout (Kubernetes' default 1 s) must cover health_probe's own wait
        # (--timeout_s, default 5 s) and the process start.
        cmd = c[probe].get("exec", {}).get("command", [])
        waits = [int(a.split("=", 1)[1]) for a in cmd if a.startswith("--timeout_s=")] or [5]
        check(c[probe].get("timeoutSeconds", 1) > waits[0],
              f"{name}: {probe} timeoutSeconds {c[probe].get('timeoutSeconds', 1)} does not cover "
              f"health_probe's {waits[0]} s")
    check("cpu" in c.get("resources", {}).get("requests", {}) and
          "memory" in c.get("resources", {}).get("requests", {}), f"{name}: no resource requests")
    check(pod(sset).get("securityContext", {}).get("fsGroup") == 10001, f"{name}: no fsGroup 10001")
    # The addresses in the config are the Services'.
    check(re.search(rf'listen_address: "0\.0\.0\.0:{port}"', run), f"{name}: config does not listen on {port}")

check('replay_address: "hanabi-replay:7100"' in run, "the learner's replay_address is not the Service")
learner = find(base, "StatefulSet", "hanabi-learner")
annotations = learner.get("spec", {}).get("template", {}).get("metadata", {}).get("annotations", {})
check(annotations.get("prometheus.io/scrape") == "true" and annotations.get("prometheus.io/port") == "7280"
      and annotations.get("prometheus.io/path") == "/metrics", f"learner scrape annotations: {annotations}")
check(7280 in {p["containerPort"] for p in container(learner).get("ports", [])}, "learner: no HTTP port")

actor = find(base, "Deployment", "hanabi-actor")
c = container(actor)
args = c.get("args", [])
for want in ("--learner=hanabi-learner:7200", "--replay=hanabi-replay:7100", "--secrets=/secrets"):
    check(want in args, f"actor args lack {want}: {args}")
check(not any(a.startswith("--actor_index") for a in args), "actors must lease their slots")
check(volume_sources(actor).get(mounts(c).get("/secrets"), {}).get("secret", {}).get("secretName", "")
      .startswith("hanabi-actor-secrets"), "actors do not mount the actors' Secret")
slots = re.search(r"num_actors: (\d+)", run)
check(slots and int(slots.group(1)) == actor["spec"]["replicas"],
      f"actor.num_actors {slots.group(1) if slots else None} != replicas {actor['spec'].get('replicas')}")

# The base runs the CPU profile, as deploy/local.sh, compose and deploy/run_*.sh do: every
# field of deploy/configs/sad_2p_cpu.textproto has its value in the base's run config (the
# cluster adds addresses, paths and its actor slots). The GPU overlay runs the paper's network.
def fields(text):
    out, section = {}, ""
    for line in text.splitlines():
        line = line.split("#", 1)[0].strip()
        if line.endswith("{"):
            section = line[:-1].strip()
        elif line == "}":
            section = ""
        elif ":" in line:
            key, value = (x.strip() for x in line.split(":", 1))
            out[f"{section}.{key}"] = value
    return out
cpu = fields(open(f"{sys.argv[4]}/deploy/configs/sad_2p_cpu.textproto").read())
mine = fields(run)
for key, value in cpu.items():
    check(mine.get(key) == value, f"the base's run config has {key}: {mine.get(key)}, the CPU profile {value}")
gpu_config = find(gpu, "ConfigMap", "hanabi-config").get("data", {}).get("run.textproto", "")
check(fields(gpu_config).get("model.hidden_size") == "512" and
      fields(gpu_config).get("model.lstm_layers") == "2", "the GPU overlay does not run the paper's network")

gpu_learner = find(gpu, "StatefulSet", "hanabi-learner")
gc = container(gpu_learner)
check(str(gc.get("resources", {}).get("limits", {}).get("nvidia.com/gpu")) == "1", "GPU overlay: no nvidia.com/gpu")
check("--set=learner.device=cuda" in gc.get("args", []), "GPU overlay: learner.device is not cuda")
check(container(find(base, "StatefulSet", "hanabi-learner")).get("resources", {}).get("limits") is None,
      "the base asks for a GPU")
check(len(gpu) == len(base), "the GPU overlay adds or drops objects")

for f in failures:
    print("FAIL:", f, file=sys.stderr)
if failures:
    sys.exit(1)
print(f"k8s: {len(base)} objects rendered and checked")
EOF

# The ConfigMap's run config starts a replay server (the config is validated whole).
if [[ -x $build_dir/replay_server/replay_server ]]; then
  "$build_dir/replay_server/replay_server" --config "$repo/deploy/k8s/base/run.textproto" \
    --listen 127.0.0.1:0 --port_file "$tmp/port" --set replay.checkpoint_path= >"$tmp/replay.log" 2>&1 &
  pid=$!
  poll_until 10 0.1 test -s "$tmp/port" ||
    { echo "FAIL: the k8s run config does not start: $(cat "$tmp/replay.log")" >&2; exit 1; }
fi
echo "k8s: all checks passed"
