#!/usr/bin/python3
"""Checks what cannot run here (no Docker engine, no cluster): the Dockerfile and the
Kubernetes/systemd files parse, their probes, ports and images agree, and every flag
they pass exists in the real binaries' --help. Then the ConfigMap's flag file really
starts natmo-server. Usage: deploy_test.py SOURCE_DIR BUILD_DIR VERSION"""
import os
import re
import subprocess
import sys
import tempfile
import time
import unittest

import yaml

SRC, BUILD, VERSION = sys.argv[1], sys.argv[2], sys.argv[3]
SERVER = os.path.join(BUILD, "server", "natmo-server")
TRAIN = os.path.join(BUILD, "client", "natmo-train")
CLI = os.path.join(BUILD, "client", "natmo")


def help_flags(*cmd):
    out = subprocess.run(list(cmd) + ["--help"], capture_output=True, text=True).stdout
    return set(re.findall(r"(--[a-z][a-z0-9-]*)", out))


def docs(name):
    with open(os.path.join(SRC, "deploy", "kubernetes", name)) as f:
        return [d for d in yaml.safe_load_all(f) if d]


def flags_in(args):
    return [a.split("=")[0] for a in re.findall(r"--[a-z][a-z0-9-]*", " ".join(args))]


class Kubernetes(unittest.TestCase):
    def setUp(self):
        self.server = {d["kind"]: d for d in docs("natmo-server.yaml")}

    def test_deployment_probes_ports_image(self):
        dep = self.server["Deployment"]
        c = dep["spec"]["template"]["spec"]["containers"][0]
        self.assertEqual(c["image"], f"natmo:{VERSION}")
        ports = {p["name"]: p["containerPort"] for p in c["ports"]}
        self.assertEqual(ports, {"grpc": 50051, "metrics": 9464})
        for probe in ("readinessProbe", "livenessProbe"):
            self.assertEqual(c[probe]["grpc"]["port"], ports["grpc"], probe)
        self.assertEqual(dep["spec"]["strategy"]["rollingUpdate"]["maxUnavailable"], 0)
        for flag in flags_in(c["args"]):
            self.assertIn(flag, help_flags(SERVER), flag)
        mounts = {m["name"]: m["mountPath"] for m in c["volumeMounts"]}
        self.assertEqual(mounts["models"], "/models")

    def test_service_is_headless_and_selectors_match(self):
        labels = self.server["Deployment"]["spec"]["template"]["metadata"]["labels"]
        svc = self.server["Service"]
        self.assertEqual(svc["spec"]["clusterIP"], "None")
        self.assertEqual(svc["spec"]["selector"], labels)
        self.assertEqual({p["port"] for p in svc["spec"]["ports"]}, {50051, 9464})
        self.assertEqual(self.server["PodDisruptionBudget"]["spec"]["selector"]["matchLabels"], labels)
        hpa = self.server["HorizontalPodAutoscaler"]["spec"]["scaleTargetRef"]
        self.assertEqual((hpa["kind"], hpa["name"]), ("Deployment", self.server["Deployment"]["metadata"]["name"]))

    def test_configmap_flags_exist_and_start_the_server(self):
        toml = self.server["ConfigMap"]["data"]["natmo-server.toml"]
        keys = re.findall(r"^([a-z][a-z0-9-]*)\s*=", toml, re.M)
        self.assertTrue(keys)
        for k in keys:
            self.assertIn("--" + k, help_flags(SERVER), k)
        with tempfile.TemporaryDirectory() as d:
            cfg = os.path.join(d, "natmo-server.toml")
            with open(cfg, "w") as f:
                f.write(toml)
            port_file = os.path.join(d, "port")
            os.mkdir(os.path.join(d, "models"))
            # With the container's environment: the startup line says malloc is on huge pages.
            container = self.server["Deployment"]["spec"]["template"]["spec"]["containers"][0]
            env = dict(os.environ, **{e["name"]: e["value"] for e in container.get("env", [])})
            p = subprocess.Popen([SERVER, "--config", cfg, "--listen", "127.0.0.1:0", "--metrics-listen", "127.0.0.1:0",
                                  "--model-dir", os.path.join(d, "models"), "--port-file", port_file],
                                 stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
            try:
                for _ in range(200):
                    if os.path.exists(port_file) or p.poll() is not None:
                        break
                    time.sleep(0.05)
                self.assertTrue(os.path.exists(port_file), "server did not start with the ConfigMap flags")
                with open(port_file) as f:
                    port = f.read().strip()
                h = subprocess.run([CLI, "health", "--server", "127.0.0.1:" + port], capture_output=True, text=True)
                self.assertEqual(h.stdout.strip(), "SERVING")
            finally:
                p.terminate()
                out = p.communicate(timeout=20)[0]
            self.assertIn("malloc on huge pages, one arena", out)

    def test_training_jobs_use_real_flags(self):
        members = docs("natmo-train-job.yaml")[0]
        self.assertEqual(members["spec"]["completionMode"], "Indexed")
        self.assertEqual(members["spec"]["completions"], 26)
        c = members["spec"]["template"]["spec"]["containers"][0]
        self.assertEqual(c["image"], f"natmo:{VERSION}")
        args = " ".join(c["args"])
        self.assertIn("--member \"$JOB_COMPLETION_INDEX\"", args)
        for flag in flags_in(c["args"]):
            self.assertIn(flag, help_flags(TRAIN), flag)
        merge = docs("natmo-train-merge.yaml")[0]
        margs = " ".join(merge["spec"]["template"]["spec"]["containers"][0]["args"])
        self.assertIn(" merge ", margs)
        for flag in flags_in([margs]):
            self.assertIn(flag, help_flags(TRAIN) | help_flags(TRAIN, "merge"), flag)


class Dockerfile(unittest.TestCase):
    def setUp(self):
        with open(os.path.join(SRC, "Dockerfile")) as f:
            self.text = f.read()

    def test_multistage_bookworm_nonroot_healthcheck(self):
        stages = re.findall(r"^FROM\s+(\S+)", self.text, re.M)
        self.assertEqual(len(stages), 2)
        self.assertTrue(all(s.startswith("debian:bookworm") for s in stages))
        user = re.findall(r"^USER\s+(\S+)", self.text, re.M)
        self.assertTrue(user and user[-1] not in ("root", "0"))
        hc = re.search(r"^HEALTHCHECK.*\n?.*CMD\s+(.*)$", self.text, re.M)
        self.assertIsNotNone(hc)
        self.assertIn("health", hc.group(1))
        self.assertEqual(sorted(re.findall(r"^EXPOSE\s+(.*)$", self.text, re.M)[0].split()), ["50051", "9464"])
        self.assertIn('ENTRYPOINT ["/usr/local/bin/natmo-server"]', self.text)
        cmd = re.search(r"^CMD\s+(\[.*\])", self.text, re.M).group(1)
        for flag in flags_in([cmd]):
            self.assertIn(flag, help_flags(SERVER), flag)
        # Only runtime libraries in the final stage: no -dev packages there.
        runtime = self.text.split("AS runtime", 1)[1]
        self.assertNotRegex(runtime, r"-dev\b")

    def test_runtime_packages_exist_in_debian(self):
        runtime = self.text.split("AS runtime", 1)[1]
        pkgs = re.findall(r"\b(lib[a-z0-9.+-]+|ca-certificates)\b", runtime.split("&&")[1])
        self.assertTrue(pkgs)
        probe = subprocess.run(["apt-cache", "show", "libc6"], capture_output=True)
        if probe.returncode != 0:
            self.skipTest("SKIPPED: apt-cache has no package lists here")
        for p in pkgs:
            r = subprocess.run(["apt-cache", "show", p], capture_output=True)
            self.assertEqual(r.returncode, 0, f"Debian has no package {p}")


class HugePages(unittest.TestCase):
    """Every launcher starts the daemon with malloc on transparent huge pages (the same
    setting as scripts/run; docs/PERFORMANCE.md, session 13, says what it saves)."""

    VALUE = "glibc.malloc.hugetlb=1:glibc.malloc.arena_max=1"
    SETTING = "GLIBC_TUNABLES=" + VALUE

    def test_every_launcher_sets_it(self):
        with open(os.path.join(SRC, "Dockerfile")) as f:
            self.assertRegex(f.read(), r"(?m)^ENV\s+" + re.escape(self.SETTING) + r"\s*$")
        with open(os.path.join(SRC, "deploy", "systemd", "natmo-server.service")) as f:
            self.assertIn("Environment=" + self.SETTING, f.read())
        container = {d["kind"]: d for d in docs("natmo-server.yaml")}["Deployment"]["spec"]["template"]["spec"]["containers"][0]
        self.assertIn(self.SETTING, ["{}={}".format(e["name"], e["value"]) for e in container.get("env", [])])
        with open(os.path.join(SRC, "scripts", "run")) as f:
            self.assertIn("GLIBC_TUNABLES=${GLIBC_TUNABLES-" + self.VALUE + "}", f.read())


class Systemd(unittest.TestCase):
    def test_unit_sandboxing_and_flags(self):
        with open(os.path.join(SRC, "deploy", "systemd", "natmo-server.service")) as f:
            unit = f.read()
        for opt in ("NoNewPrivileges=yes", "ProtectSystem=strict", "DynamicUser=yes", "PrivateTmp=yes",
                    "ExecReload=/bin/kill -HUP $MAINPID"):
            self.assertIn(opt, unit)
        with open(os.path.join(SRC, "deploy", "systemd", "natmo-server.toml")) as f:
            for k in re.findall(r"^([a-z][a-z0-9-]*)\s*=", f.read(), re.M):
                self.assertIn("--" + k, help_flags(SERVER), k)


if __name__ == "__main__":
    unittest.main(argv=sys.argv[:1], verbosity=2)
