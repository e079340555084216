"""The deploy tests' fleet: deploy/cluster-local.sh (3 `isowave serve` instances and HAProxy or nginx on loopback,
over TLS with its own certificate) started for a test, its cluster.json read back, and the instances killed,
signalled and restarted on their ports. Sessions go through the proxy with the reference Python client
(proto/clients/python), which reconnects by itself."""
import json
import os
import signal
import ssl
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
sys.path.insert(0, os.path.join(ROOT, "proto", "clients", "python"))
import isowave_client as ic  # noqa: E402

BIN = os.environ.get("ISOWAVE_BIN", os.path.join(ROOT, "build", "isowave"))
SIDE = 24  # small synthetic spheres: a tree builds in milliseconds, so the tests time routing, not builds
CAMERA = {"eye": [80.0, -60.0, 50.0], "target": [(SIDE - 1) / 2] * 3, "up": [0, 0, 1], "fovy": 30}


def figures(**kv):
    """The test's figures as one JSON line on stdout (the README's deploy table quotes them)."""
    print(json.dumps(kv), flush=True)


def percentile(values, q):
    v = sorted(values)
    return v[min(len(v) - 1, int(round(q * (len(v) - 1))))] if v else float("nan")


def free_port():
    import socket
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Fleet:
    """deploy/cluster-local.sh in a temporary folder. Use in a try/finally with stop()."""

    def __init__(self, proxy="haproxy", datasets=12, extra=()):
        self.dir = tempfile.TemporaryDirectory(prefix="iso-fleet-")
        self.datasets = [f"d{i:02d}" for i in range(1, datasets + 1)]
        # Every test client is 127.0.0.1 (forwarded by the proxy): the per-client limit (16) would refuse them.
        serve = ["--threads", "1", "--log-level", "info", "--failure-backoff", "0", "--max-sessions-per-client", "200"]
        for d in self.datasets:
            serve += ["--dataset", f"{d}=synth:sphere:{SIDE}"]
        serve += list(extra)
        self.port = free_port()
        self.log = open(os.path.join(self.dir.name, "cluster-local.out"), "wb")
        env = dict(os.environ, ISOWAVE_BIN=BIN)
        self.proc = subprocess.Popen([os.path.join(ROOT, "deploy", "cluster-local.sh"), "--proxy", proxy, "--port",
                                      str(self.port), "--dir", self.dir.name, "--", *serve],
                                     cwd=ROOT, env=env, stdout=self.log, stderr=subprocess.STDOUT,
                                     start_new_session=True)
        self.procs = {}  # instances this test restarted: name -> Popen
        path = os.path.join(self.dir.name, "cluster.json")
        deadline = time.monotonic() + 120
        while not os.path.exists(path):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                why = self.tail("cluster-local.out")
                self.stop()  # whatever it started goes with it
                raise RuntimeError(f"cluster-local.sh did not come up: {why}")
            time.sleep(0.05)
        with open(path) as f:
            self.info = json.load(f)
        self.url = self.info["url"].rstrip("/")
        self.ssl = ssl.create_default_context(cafile=self.info["ca"])
        self.instances = {i["name"]: dict(i) for i in self.info["instances"]}

    def tail(self, name, n=3000):
        try:
            with open(os.path.join(self.dir.name, name), "rb") as f:
                return f.read()[-n:].decode(errors="replace")
        except OSError as e:
            return str(e)

    def print_logs(self):
        """Every instance's log (and its restart's) and the proxy's, on stderr: for a failing test."""
        for n in self.instances:
            print(f"---- {n} ----\n{self.tail(n + '.log', 1500)}\n{self.tail(n + '.restart.log', 1500)}",
                  file=sys.stderr)
        print(f"---- proxy ----\n{self.tail('proxy.log', 3000)}", file=sys.stderr)

    def client(self, **kw):
        return ic.Client(self.url, ssl_context=self.ssl, **kw)

    def session(self, dataset, reconnect_for=30.0):
        return self.client().ws_session(dataset, timeout=30, reconnect_for=reconnect_for)

    def direct(self, name, path, timeout=5):
        """(status, body) of a GET straight to one instance (not through the proxy)."""
        url = f"http://127.0.0.1:{self.instances[name]['port']}{path}"
        try:
            with urllib.request.urlopen(url, timeout=timeout) as r:
                return r.status, r.read().decode()
        except urllib.error.HTTPError as e:
            return e.code, e.read().decode()

    def health(self, name):
        status, body = self.direct(name, "/api/health")
        return status, json.loads(body)

    def builds(self, name):
        """isowave_tree_builds_total by dataset, from the instance's /metrics."""
        _, text = self.direct(name, "/metrics")
        out = {}
        for line in text.splitlines():
            if line.startswith("isowave_tree_builds_total{"):
                ds = line.split('dataset="', 1)[1].split('"', 1)[0]
                out[ds] = int(float(line.rsplit(" ", 1)[1]))
        return out

    def alive(self, name):
        try:
            os.kill(self.instances[name]["pid"], 0)
        except ProcessLookupError:
            return False
        p = self.procs.get(name)
        return p is None or p.poll() is None

    def signal(self, name, sig):
        os.kill(self.instances[name]["pid"], sig)

    def wait_exit(self, name, timeout):
        """The exit status of an instance (restarted ones: their Popen; cluster-local's: polled, status unknown)."""
        p = self.procs.get(name)
        if p is not None:
            return p.wait(timeout)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not self.alive(name):
                return None
            time.sleep(0.02)
        raise TimeoutError(f"{name} still running after {timeout} s")

    def restart(self, name):
        """Starts the instance again with its command line, on its port (the proxy's configuration names it)."""
        cmd = self.instances[name]["command"].replace("127.0.0.1:0", f"127.0.0.1:{self.instances[name]['port']}")
        with open(os.path.join(self.dir.name, f"{name}.restart.log"), "wb") as log:
            p = subprocess.Popen(["bash", "-c", "exec " + cmd], stdout=log, stderr=subprocess.STDOUT)
        self.procs[name] = p
        self.instances[name]["pid"] = p.pid
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                if self.health(name)[0] == 200:
                    return p
            except OSError:
                pass
            time.sleep(0.05)
        raise RuntimeError(f"{name} did not come back: {self.tail(name + '.restart.log')}")

    def stop(self):
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
        try:
            self.proc.wait(20)
        except subprocess.TimeoutExpired:
            os.killpg(self.proc.pid, signal.SIGKILL)
        for p in self.procs.values():
            try:
                p.wait(5)
            except subprocess.TimeoutExpired:
                p.kill()
        self.log.close()
        self.dir.cleanup()


class Driver(threading.Thread):
    """One WebSocket session through the proxy that renders its dataset over and over (a slowly turning camera,
    so no two requests are alike), noting for every frame when it came and which instance made it."""

    def __init__(self, fleet, dataset, pause_s=0.03):
        super().__init__(daemon=True)
        self.fleet, self.dataset, self.pause_s = fleet, dataset, pause_s
        self.frames = []  # (monotonic time, instance)
        self.errors = []
        self.session = None
        self.stop_event = threading.Event()
        self.ready = threading.Event()

    def run(self):
        try:
            self.session = self.fleet.session(self.dataset)
            k = 0
            while not self.stop_event.is_set():
                cam = dict(CAMERA, eye=[80.0 + (k % 50) * 0.1, -60.0, 50.0])
                header, jpeg = self.session.render(camera=cam, iso=[{"value": 300}], width=48, height=36)
                if jpeg[:2] != b"\xff\xd8":
                    self.errors.append("not a JPEG")
                self.frames.append((time.monotonic(), header.get("instance")))
                self.ready.set()
                k += 1
                time.sleep(self.pause_s)
        except Exception as e:  # noqa: BLE001: a test failure, reported by the test
            self.errors.append(repr(e))
            self.ready.set()
        finally:
            if self.session is not None:
                try:
                    self.session.close()
                except Exception:  # noqa: BLE001
                    pass

    def stop(self):
        self.stop_event.set()
        self.join(40)

    def instance(self):
        return self.frames[-1][1] if self.frames else None

    def gap_after(self, t, away_from=None):
        """Seconds from t to the first frame after it (from an instance other than `away_from`; a frame of the
        old instance may still arrive just after t); None if none came."""
        for when, instance in self.frames:
            if when > t and instance != away_from:
                return when - t
        return None

    def instances_after(self, t):
        return {i for when, i in self.frames if when > t}
