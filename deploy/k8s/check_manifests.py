#!/usr/bin/python3
"""Offline check of deploy/k8s (no cluster, no network): run by check.sh.

kubectl cannot validate without an API server (even --dry-run=client asks it for discovery), so this checks
1. structure: every document parses, has apiVersion/kind/metadata.name and no namespace, and the objects the
   manifests use (pod spec, container, probe, service, ...) carry only keys the Kubernetes API knows, with the
   right types (a typo like "readinesProbe", a number where a string goes, a bool annotation fail);
2. the design: StatefulSet <-> headless Service, replicas <-> HAProxy servers and ids, the serve flags (known
   to tools/isowave/cmd_serve.cpp) <-> the mounts, probes, grace period > preStop + --drain-timeout, PDB, ServiceMonitor, annotations, the HAProxy
   Deployment/Service/ConfigMap and the directives haproxy.cfg relies on;
3. haproxy -c on the haproxy.cfg taken from the rendered ConfigMap (throwaway certificate, init-addr none).

Usage: check_manifests.py RENDERED.yaml  (the output of kubectl kustomize deploy/k8s)
       check_manifests.py --dir deploy/k8s  (without kubectl: reads kustomization.yaml itself)
Exit 1 with one line per problem on stderr.
"""
import os
import re
import shutil
import subprocess
import sys
import tempfile

import yaml

errors = []


def err(msg):
    errors.append(msg)


# ---------------------------------------------------------------------------------------------------------------
# Loading


def load_rendered(path):
    with open(path) as f:
        return [d for d in yaml.safe_load_all(f) if d is not None]


def load_dir(root):
    """What kubectl kustomize does with this kustomization (resources + configMapGenerator), minus the hash."""
    with open(os.path.join(root, "kustomization.yaml")) as f:
        k = yaml.safe_load(f)
    docs = []
    for r in k.get("resources", []):
        with open(os.path.join(root, r)) as f:
            docs += [d for d in yaml.safe_load_all(f) if d is not None]
    for g in k.get("configMapGenerator", []):
        data = {}
        for fn in g.get("files", []):
            with open(os.path.join(root, fn)) as f:
                data[os.path.basename(fn)] = f.read()
        docs.append({"apiVersion": "v1", "kind": "ConfigMap", "metadata": {"name": g["name"]}, "data": data})
    return docs


# ---------------------------------------------------------------------------------------------------------------
# Structure: known keys and types of the API objects these manifests use

STR, INT, BOOL, MAP, LIST = str, int, bool, dict, list
QUANTITY = (str, int)
INT_OR_STR = (int, str)

META = {"name": STR, "namespace": STR, "labels": MAP, "annotations": MAP, "generateName": STR}
LABEL_SELECTOR = {"matchLabels": MAP, "matchExpressions": LIST}
HTTP_GET = {"path": STR, "port": INT_OR_STR, "host": STR, "scheme": STR, "httpHeaders": LIST}
TCP_SOCKET = {"port": INT_OR_STR, "host": STR}
EXEC = {"command": LIST}
PROBE = {"httpGet": HTTP_GET, "tcpSocket": TCP_SOCKET, "exec": EXEC, "grpc": MAP, "initialDelaySeconds": INT,
         "periodSeconds": INT, "timeoutSeconds": INT, "successThreshold": INT, "failureThreshold": INT,
         "terminationGracePeriodSeconds": INT}
HANDLER = {"httpGet": HTTP_GET, "tcpSocket": TCP_SOCKET, "exec": EXEC, "sleep": {"seconds": INT}}
LIFECYCLE = {"preStop": HANDLER, "postStart": HANDLER}
CONTAINER_PORT = {"name": STR, "containerPort": INT, "protocol": STR, "hostPort": INT, "hostIP": STR}
ENV_VAR = {"name": STR, "value": STR,
           "valueFrom": {"fieldRef": {"fieldPath": STR, "apiVersion": STR},
                         "resourceFieldRef": {"resource": STR, "containerName": STR, "divisor": QUANTITY},
                         "secretKeyRef": {"name": STR, "key": STR, "optional": BOOL},
                         "configMapKeyRef": {"name": STR, "key": STR, "optional": BOOL}}}
RESOURCES = {"requests": MAP, "limits": MAP, "claims": LIST}
SECCOMP = {"type": STR, "localhostProfile": STR}
CONTAINER_SC = {"allowPrivilegeEscalation": BOOL, "readOnlyRootFilesystem": BOOL, "privileged": BOOL,
                "runAsNonRoot": BOOL, "runAsUser": INT, "runAsGroup": INT, "procMount": STR,
                "capabilities": {"add": LIST, "drop": LIST}, "seccompProfile": SECCOMP, "seLinuxOptions": MAP,
                "appArmorProfile": MAP, "windowsOptions": MAP}
POD_SC = {"runAsNonRoot": BOOL, "runAsUser": INT, "runAsGroup": INT, "fsGroup": INT,
          "fsGroupChangePolicy": STR, "supplementalGroups": LIST, "supplementalGroupsPolicy": STR,
          "seccompProfile": SECCOMP, "sysctls": LIST, "seLinuxOptions": MAP, "seLinuxChangePolicy": STR,
          "appArmorProfile": MAP, "windowsOptions": MAP}
VOLUME_MOUNT = {"name": STR, "mountPath": STR, "readOnly": BOOL, "subPath": STR, "subPathExpr": STR,
                "mountPropagation": STR, "recursiveReadOnly": STR}
CONTAINER = {"name": STR, "image": STR, "imagePullPolicy": STR, "command": LIST, "args": LIST, "workingDir": STR,
             "env": LIST, "envFrom": LIST, "ports": LIST, "resources": RESOURCES, "resizePolicy": LIST,
             "startupProbe": PROBE, "readinessProbe": PROBE, "livenessProbe": PROBE, "lifecycle": LIFECYCLE,
             "securityContext": CONTAINER_SC, "volumeMounts": LIST, "volumeDevices": LIST, "restartPolicy": STR,
             "terminationMessagePath": STR, "terminationMessagePolicy": STR, "stdin": BOOL, "stdinOnce": BOOL,
             "tty": BOOL}
KEY_TO_PATH = {"key": STR, "path": STR, "mode": INT}
VOLUME_SOURCES = {
    "secret": {"secretName": STR, "items": LIST, "defaultMode": INT, "optional": BOOL},
    "configMap": {"name": STR, "items": LIST, "defaultMode": INT, "optional": BOOL},
    "emptyDir": {"medium": STR, "sizeLimit": QUANTITY},
    "persistentVolumeClaim": {"claimName": STR, "readOnly": BOOL},
    "projected": MAP, "downwardAPI": MAP, "hostPath": MAP, "ephemeral": MAP, "csi": MAP, "nfs": MAP,
}
POD_SPEC = {"containers": LIST, "initContainers": LIST, "volumes": LIST, "securityContext": POD_SC,
            "terminationGracePeriodSeconds": INT, "affinity": MAP, "tolerations": LIST, "nodeSelector": MAP,
            "topologySpreadConstraints": LIST, "serviceAccountName": STR, "automountServiceAccountToken": BOOL,
            "enableServiceLinks": BOOL, "priorityClassName": STR, "runtimeClassName": STR, "dnsPolicy": STR,
            "dnsConfig": MAP, "hostNetwork": BOOL, "hostPID": BOOL, "hostIPC": BOOL, "hostUsers": BOOL,
            "imagePullSecrets": LIST, "restartPolicy": STR, "schedulerName": STR, "shareProcessNamespace": BOOL,
            "activeDeadlineSeconds": INT, "hostname": STR, "subdomain": STR, "setHostnameAsFQDN": BOOL,
            "readinessGates": LIST, "preemptionPolicy": STR, "priority": INT, "overhead": MAP, "os": MAP,
            "hostAliases": LIST, "schedulingGates": LIST, "resourceClaims": LIST, "resources": RESOURCES}
POD_TEMPLATE = {"metadata": META, "spec": POD_SPEC}
PVC_SPEC = {"accessModes": LIST, "resources": RESOURCES, "storageClassName": STR, "volumeMode": STR,
            "selector": LABEL_SELECTOR, "dataSource": MAP, "dataSourceRef": MAP, "volumeName": STR,
            "volumeAttributesClassName": STR}
STS_SPEC = {"serviceName": STR, "replicas": INT, "selector": LABEL_SELECTOR, "template": POD_TEMPLATE,
            "volumeClaimTemplates": LIST, "podManagementPolicy": STR,
            "updateStrategy": {"type": STR, "rollingUpdate": {"partition": INT, "maxUnavailable": INT_OR_STR}},
            "minReadySeconds": INT, "revisionHistoryLimit": INT, "persistentVolumeClaimRetentionPolicy": MAP,
            "ordinals": MAP}
DEPLOY_SPEC = {"replicas": INT, "selector": LABEL_SELECTOR, "template": POD_TEMPLATE,
               "strategy": {"type": STR, "rollingUpdate": {"maxUnavailable": INT_OR_STR, "maxSurge": INT_OR_STR}},
               "minReadySeconds": INT, "revisionHistoryLimit": INT, "progressDeadlineSeconds": INT, "paused": BOOL}
SERVICE_PORT = {"name": STR, "port": INT, "targetPort": INT_OR_STR, "protocol": STR, "nodePort": INT,
                "appProtocol": STR}
SERVICE_SPEC = {"type": STR, "clusterIP": STR, "clusterIPs": LIST, "selector": MAP, "ports": LIST,
                "publishNotReadyAddresses": BOOL, "externalTrafficPolicy": STR, "internalTrafficPolicy": STR,
                "sessionAffinity": STR, "sessionAffinityConfig": MAP, "loadBalancerClass": STR,
                "loadBalancerIP": STR, "loadBalancerSourceRanges": LIST, "externalIPs": LIST, "externalName": STR,
                "ipFamilies": LIST, "ipFamilyPolicy": STR, "allocateLoadBalancerNodePorts": BOOL,
                "healthCheckNodePort": INT, "trafficDistribution": STR}
PDB_SPEC = {"maxUnavailable": INT_OR_STR, "minAvailable": INT_OR_STR, "selector": LABEL_SELECTOR,
            "unhealthyPodEvictionPolicy": STR}
SM_SECRET_KEY = {"name": STR, "key": STR, "optional": BOOL}
SM_ENDPOINT = {"port": STR, "targetPort": INT_OR_STR, "path": STR, "scheme": STR, "interval": STR,
               "scrapeTimeout": STR, "params": MAP, "honorLabels": BOOL, "honorTimestamps": BOOL,
               "authorization": {"type": STR, "credentials": SM_SECRET_KEY},
               "bearerTokenSecret": SM_SECRET_KEY, "basicAuth": MAP, "tlsConfig": MAP, "relabelings": LIST,
               "metricRelabelings": LIST, "followRedirects": BOOL, "enableHttp2": BOOL, "proxyUrl": STR,
               "oauth2": MAP, "filterRunning": BOOL}
SM_SPEC = {"selector": LABEL_SELECTOR, "endpoints": LIST, "namespaceSelector": MAP, "jobLabel": STR,
           "targetLabels": LIST, "podTargetLabels": LIST, "sampleLimit": INT}

KINDS = {  # kind -> (apiVersion, top-level keys)
    "Service": ("v1", {"spec": SERVICE_SPEC}),
    "ConfigMap": ("v1", {"data": MAP, "binaryData": MAP, "immutable": BOOL}),
    "StatefulSet": ("apps/v1", {"spec": STS_SPEC}),
    "Deployment": ("apps/v1", {"spec": DEPLOY_SPEC}),
    "PodDisruptionBudget": ("policy/v1", {"spec": PDB_SPEC}),
    "ServiceMonitor": ("monitoring.coreos.com/v1", {"spec": SM_SPEC}),
}


def check_keys(obj, schema, where):
    if not isinstance(obj, dict):
        err(f"{where}: expected a mapping, got {type(obj).__name__}")
        return
    for k, v in obj.items():
        if k not in schema:
            err(f"{where}: unknown field '{k}'")
            continue
        check_value(v, schema[k], f"{where}.{k}")


def check_value(v, t, where):
    if isinstance(t, dict):
        check_keys(v, t, where)
    elif isinstance(t, tuple):
        if isinstance(v, bool) or not isinstance(v, t):
            err(f"{where}: expected {'/'.join(x.__name__ for x in t)}, got {type(v).__name__}")
    elif t is INT:
        if isinstance(v, bool) or not isinstance(v, int):
            err(f"{where}: expected int, got {type(v).__name__} {v!r}")
    elif not isinstance(v, t):
        err(f"{where}: expected {t.__name__}, got {type(v).__name__} {v!r}")


def check_string_map(m, where):
    for k, v in (m or {}).items():
        if not isinstance(k, str) or not isinstance(v, str):
            err(f"{where}: {k!r}: {v!r} must be a string (quote it)")


def check_list_of(items, schema, where, required=()):
    for i, item in enumerate(items or []):
        w = f"{where}[{i}]"
        check_keys(item, schema, w)
        for r in required:
            if isinstance(item, dict) and r not in item:
                err(f"{w}: missing '{r}'")


def check_pod_template(tpl, where):
    check_string_map(tpl.get("metadata", {}).get("labels"), f"{where}.metadata.labels")
    check_string_map(tpl.get("metadata", {}).get("annotations"), f"{where}.metadata.annotations")
    spec = tpl.get("spec") or {}
    if not spec.get("containers"):
        err(f"{where}.spec.containers: none")
    for i, c in enumerate(spec.get("containers") or []):
        w = f"{where}.spec.containers[{i}]"
        check_keys(c, CONTAINER, w)
        for r in ("name", "image"):
            if r not in c:
                err(f"{w}: missing '{r}'")
        for key in ("args", "command"):
            for j, a in enumerate(c.get(key) or []):
                if not isinstance(a, str):
                    err(f"{w}.{key}[{j}]: {a!r} must be a string (quote it)")
        check_list_of(c.get("ports"), CONTAINER_PORT, f"{w}.ports", ("containerPort",))
        check_list_of(c.get("env"), ENV_VAR, f"{w}.env", ("name",))
        check_list_of(c.get("volumeMounts"), VOLUME_MOUNT, f"{w}.volumeMounts", ("name", "mountPath"))
        for kind in ("requests", "limits"):
            for k, q in ((c.get("resources") or {}).get(kind) or {}).items():
                if isinstance(q, bool) or not isinstance(q, (str, int)):
                    err(f"{w}.resources.{kind}.{k}: {q!r} is not a quantity")
        for p in ("startupProbe", "readinessProbe", "livenessProbe"):
            probe = c.get(p)
            if probe is not None and sum(h in probe for h in ("httpGet", "tcpSocket", "exec", "grpc")) != 1:
                err(f"{w}.{p}: needs exactly one of httpGet, tcpSocket, exec, grpc")
    for i, v in enumerate(spec.get("volumes") or []):
        w = f"{where}.spec.volumes[{i}]"
        if "name" not in v:
            err(f"{w}: missing 'name'")
        sources = [k for k in v if k != "name"]
        if len(sources) != 1:
            err(f"{w}: needs exactly one volume source, has {sources}")
        for s in sources:
            if s not in VOLUME_SOURCES:
                err(f"{w}: unknown volume source '{s}'")
            else:
                check_value(v[s], VOLUME_SOURCES[s], f"{w}.{s}")
                if s in ("secret", "configMap"):
                    check_list_of(v[s].get("items"), KEY_TO_PATH, f"{w}.{s}.items", ("key", "path"))


def check_structure(docs):
    for i, d in enumerate(docs):
        if not isinstance(d, dict):
            err(f"document {i}: not a mapping")
            continue
        kind, name = d.get("kind"), (d.get("metadata") or {}).get("name")
        where = f"{kind}/{name}"
        if not kind or not d.get("apiVersion") or not name:
            err(f"document {i}: needs apiVersion, kind and metadata.name")
            continue
        if kind not in KINDS:
            err(f"{where}: unexpected kind")
            continue
        api, top = KINDS[kind]
        if d["apiVersion"] != api:
            err(f"{where}: apiVersion {d['apiVersion']}, expected {api}")
        check_keys(d, {"apiVersion": STR, "kind": STR, "metadata": META, **top}, where)
        meta = d.get("metadata") or {}
        if "namespace" in meta:
            err(f"{where}: sets metadata.namespace (the set must stay namespace-less)")
        check_string_map(meta.get("labels"), f"{where}.metadata.labels")
        check_string_map(meta.get("annotations"), f"{where}.metadata.annotations")
        spec = d.get("spec") or {}
        if kind in ("StatefulSet", "Deployment"):
            if "template" not in spec or "selector" not in spec:
                err(f"{where}: needs spec.selector and spec.template")
                continue
            check_pod_template(spec["template"], f"{where}.spec.template")
            sel = (spec.get("selector") or {}).get("matchLabels") or {}
            labels = (spec["template"].get("metadata") or {}).get("labels") or {}
            if not sel or any(labels.get(k) != v for k, v in sel.items()):
                err(f"{where}: spec.selector.matchLabels {sel} does not select the template's labels {labels}")
        if kind == "StatefulSet":
            if not spec.get("serviceName"):
                err(f"{where}: spec.serviceName missing")
            for j, t in enumerate(spec.get("volumeClaimTemplates") or []):
                check_keys(t, {"metadata": META, "spec": PVC_SPEC}, f"{where}.spec.volumeClaimTemplates[{j}]")
        if kind == "Service":
            check_list_of(spec.get("ports"), SERVICE_PORT, f"{where}.spec.ports", ("port",))
            check_string_map(spec.get("selector"), f"{where}.spec.selector")
        if kind == "ServiceMonitor":
            check_list_of(spec.get("endpoints"), SM_ENDPOINT, f"{where}.spec.endpoints")


# ---------------------------------------------------------------------------------------------------------------
# The design


def one(docs, kind, name=None, prefix=None):
    found = [d for d in docs if d.get("kind") == kind and (
        (name is not None and d["metadata"]["name"] == name) or
        (prefix is not None and re.fullmatch(re.escape(prefix) + r"(-[a-z0-9]{10})?", d["metadata"]["name"])))]
    if len(found) != 1:
        err(f"expected one {kind} {name or prefix + '[-hash]'}, found {len(found)}")
        return None
    return found[0]


def selects(selector, labels):
    return bool(selector) and all(labels.get(k) == v for k, v in selector.items())


def flag(args, name):
    """The value after --name in a container's args (None when absent)."""
    for i, a in enumerate(args):
        if a == name and i + 1 < len(args):
            return args[i + 1]
        if a.startswith(name + "="):
            return a.split("=", 1)[1]
    return None


def port_number(container, port):
    if isinstance(port, int):
        return port
    for p in container.get("ports") or []:
        if p.get("name") == port:
            return p.get("containerPort")
    err(f"container {container.get('name')}: no port named {port!r}")
    return None


def mount_for(container, path):
    """The volumeMount that holds path."""
    best = None
    for m in container.get("volumeMounts") or []:
        mp = m["mountPath"].rstrip("/")
        if path == mp or path.startswith(mp + "/"):
            if best is None or len(mp) > len(best["mountPath"]):
                best = m
    return best


def check_design(docs):
    headless = one(docs, "Service", "isowave-headless")
    sts = one(docs, "StatefulSet", "isowave")
    pdb = one(docs, "PodDisruptionBudget", "isowave")
    sm = one(docs, "ServiceMonitor", "isowave")
    hdep = one(docs, "Deployment", "haproxy")
    hsvc = one(docs, "Service", "haproxy")
    cm = one(docs, "ConfigMap", prefix="haproxy-config")
    if not all((headless, sts, pdb, sm, hdep, hsvc, cm)):
        return None

    # StatefulSet <-> headless Service
    s = sts["spec"]
    pod = s["template"]
    pod_labels = pod["metadata"].get("labels") or {}
    if s.get("serviceName") != headless["metadata"]["name"]:
        err(f"StatefulSet serviceName {s.get('serviceName')!r} is not the headless Service "
            f"{headless['metadata']['name']!r}")
    if headless["spec"].get("clusterIP") != "None":
        err("Service isowave-headless: clusterIP must be None (headless)")
    if not selects(headless["spec"].get("selector"), pod_labels):
        err("Service isowave-headless: selector does not select the StatefulSet's pods")
    replicas = s.get("replicas")
    if replicas != 3:
        err(f"StatefulSet replicas {replicas}, expected 3")

    cs = [c for c in pod["spec"]["containers"] if c["name"] == "isowave"]
    if len(cs) != 1:
        err("StatefulSet: no container named isowave")
        return None
    c = cs[0]
    args = c.get("args") or []
    if not args or args[0] != "serve":
        err("isowave container: args must start with 'serve' (the image's ENTRYPOINT is isowave)")
    http_port = port_number(c, "http")
    if flag(args, "--listen") != f"0.0.0.0:{http_port}":
        err(f"isowave: --listen {flag(args, '--listen')!r}, expected 0.0.0.0:{http_port}")
    if flag(args, "--instance") != "$(POD_NAME)":
        err("isowave: --instance must be $(POD_NAME)")
    env = {e["name"]: e for e in c.get("env") or []}
    if (((env.get("POD_NAME") or {}).get("valueFrom") or {}).get("fieldRef") or {}).get("fieldPath") \
            != "metadata.name":
        err("isowave: env POD_NAME must come from fieldRef metadata.name")
    # Every flag the pods pass is one `isowave serve` has (read from the source, when this is a checkout).
    src = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "tools", "isowave", "cmd_serve.cpp")
    if os.path.exists(src):
        with open(src) as f:
            known = set(re.findall(r'add_(?:option|flag)\("(--[a-z0-9-]+)', f.read()))
        for a in args:
            if a.startswith("--") and a.split("=", 1)[0] not in known:
                err(f"isowave: {a.split('=', 1)[0]} is not an option of isowave serve (tools/isowave/cmd_serve.cpp)")
    if not flag(args, "--trusted-proxy"):
        err("isowave: --trusted-proxy missing (HAProxy's X-Forwarded-For would be ignored)")
    try:
        drain = int(flag(args, "--drain-timeout") or "x")
    except ValueError:
        err("isowave: --drain-timeout missing or not an integer")
        drain = 30

    # Volumes behind the flags
    vols = {v["name"]: v for v in pod["spec"].get("volumes") or []}
    claims = {t["metadata"]["name"] for t in s.get("volumeClaimTemplates") or []}
    data_dir = flag(args, "--data-dir")
    m = mount_for(c, data_dir or "")
    if not data_dir or not m or m["name"] not in claims:
        err(f"isowave: --data-dir {data_dir!r} is not a mounted volumeClaimTemplate")
    elif not m.get("readOnly"):
        err("isowave: the data volume must be mounted readOnly")
    token_secret = None
    for fl, key in (("--token-file", "token"), ("--admin-token-file", "admin-token")):
        path = flag(args, fl)
        m = mount_for(c, path or "")
        v = vols.get(m["name"]) if m else None
        if not path or not v or "secret" not in v:
            err(f"isowave: {fl} {path!r} is not in a mounted Secret")
            continue
        rel = os.path.relpath(path, m["mountPath"])
        items = {i["path"]: i["key"] for i in v["secret"].get("items") or []}
        if items and items.get(rel) != key:
            err(f"isowave: {fl} {path}: the Secret's items map {rel!r} to {items.get(rel)!r}, expected {key!r}")
        if fl == "--token-file":
            token_secret = (v["secret"]["secretName"], items.get(rel, rel))
    for name in vols:
        if not any(mm["name"] == name for mm in c.get("volumeMounts") or []):
            err(f"StatefulSet: volume {name} is not mounted")
    for mm in c.get("volumeMounts") or []:
        if mm["name"] not in vols and mm["name"] not in claims:
            err(f"isowave: volumeMount {mm['name']} names no volume or claim template")

    # Resources
    res = c.get("resources") or {}
    if str((res.get("limits") or {}).get("nvidia.com/gpu")) != "1":
        err("isowave: resources.limits nvidia.com/gpu must be 1")
    for r in ("cpu", "memory"):
        if r not in (res.get("requests") or {}):
            err(f"isowave: resources.requests.{r} missing")

    # Probes
    for p in ("startupProbe", "readinessProbe"):
        pr = c.get(p) or {}
        hg = pr.get("httpGet") or {}
        if hg.get("path") != "/api/health" or port_number(c, hg.get("port")) != http_port:
            err(f"isowave: {p} must be httpGet /api/health on the http port")
    sp = c.get("startupProbe") or {}
    if sp.get("periodSeconds", 10) * sp.get("failureThreshold", 3) < 600:
        err("isowave: startupProbe allows under 10 minutes (trees are built at start)")
    lp = c.get("livenessProbe") or {}
    if "tcpSocket" not in lp:
        err("isowave: livenessProbe must be tcpSocket (a draining pod answers 503 on /api/health)")
    elif port_number(c, lp["tcpSocket"].get("port")) != http_port:
        err("isowave: livenessProbe must connect to the http port")

    # Shutdown
    pre = ((c.get("lifecycle") or {}).get("preStop") or {})
    pre_s = (pre.get("sleep") or {}).get("seconds")
    if pre_s is None and "exec" in pre:
        cmd = pre["exec"].get("command") or []
        pre_s = int(cmd[1]) if len(cmd) == 2 and cmd[0] in ("sleep", "/bin/sleep") and cmd[1].isdigit() else None
    if pre_s is None:
        err("isowave: lifecycle.preStop must be a sleep (sleep action or exec sleep N)")
        pre_s = 0
    grace = pod["spec"].get("terminationGracePeriodSeconds", 30)
    if grace <= pre_s + drain:
        err(f"isowave: terminationGracePeriodSeconds {grace} must exceed preStop {pre_s} + --drain-timeout {drain}")

    # Prometheus
    ann = pod["metadata"].get("annotations") or {}
    want = {"prometheus.io/scrape": "true", "prometheus.io/port": str(http_port), "prometheus.io/path": "/metrics"}
    for k, v in want.items():
        if ann.get(k) != v:
            err(f"isowave pods: annotation {k} is {ann.get(k)!r}, expected {v!r}")

    # PodDisruptionBudget
    if pdb["spec"].get("maxUnavailable") != 1:
        err("PodDisruptionBudget: maxUnavailable must be 1")
    if not selects((pdb["spec"].get("selector") or {}).get("matchLabels"), pod_labels):
        err("PodDisruptionBudget: selector does not select the isowave pods")

    # ServiceMonitor
    if not selects((sm["spec"].get("selector") or {}).get("matchLabels"), headless["metadata"].get("labels") or {}):
        err("ServiceMonitor: selector does not select Service isowave-headless")
    eps = sm["spec"].get("endpoints") or []
    svc_ports = {p.get("name") for p in headless["spec"].get("ports") or []}
    if len(eps) != 1:
        err("ServiceMonitor: expected one endpoint")
    for ep in eps:
        if ep.get("port") not in svc_ports:
            err(f"ServiceMonitor: port {ep.get('port')!r} is not a named port of isowave-headless")
        if ep.get("path") != "/metrics":
            err("ServiceMonitor: path must be /metrics")
        cred = (ep.get("authorization") or {}).get("credentials") or ep.get("bearerTokenSecret")
        if not cred or (cred.get("name"), cred.get("key")) != token_secret:
            err(f"ServiceMonitor: bearer token {cred} is not the pods' --token-file Secret key {token_secret}")

    # HAProxy Deployment and Service
    hp = hdep["spec"]["template"]
    hcs = hp["spec"]["containers"]
    hc = hcs[0] if len(hcs) == 1 else None
    if hc is None:
        err("Deployment haproxy: expected one container")
        return None
    if not re.fullmatch(r"haproxy:2\.6(\.\d+)?(-\S+)?", hc.get("image", "")):
        err(f"Deployment haproxy: image {hc.get('image')!r}, expected haproxy:2.6")
    hvols = {v["name"]: v for v in hp["spec"].get("volumes") or []}
    cfg_mount = mount_for(hc, "/usr/local/etc/haproxy/haproxy.cfg")
    if not cfg_mount or (hvols.get(cfg_mount["name"], {}).get("configMap") or {}).get("name") \
            != cm["metadata"]["name"]:
        err(f"Deployment haproxy: ConfigMap {cm['metadata']['name']} is not mounted at /usr/local/etc/haproxy")
    if "haproxy.cfg" not in (cm.get("data") or {}):
        err("ConfigMap haproxy-config: no haproxy.cfg key")
        return None
    henv = {e["name"]: e for e in hc.get("env") or []}
    if (((henv.get("POD_NAMESPACE") or {}).get("valueFrom") or {}).get("fieldRef") or {}).get("fieldPath") \
            != "metadata.namespace":
        err("Deployment haproxy: env POD_NAMESPACE must come from fieldRef metadata.namespace")
    if "CLUSTER_DOMAIN" not in henv:
        err("Deployment haproxy: env CLUSTER_DOMAIN missing")
    if not selects(hsvc["spec"].get("selector"), hp["metadata"].get("labels") or {}):
        err("Service haproxy: selector does not select the HAProxy pods")
    if hsvc["spec"].get("type") not in ("LoadBalancer", "NodePort"):
        err("Service haproxy: type must be LoadBalancer or NodePort")
    https = [p for p in hsvc["spec"].get("ports") or [] if p.get("port") == 443]
    tls_target = port_number(hc, https[0].get("targetPort", 443)) if https else None
    if not https:
        err("Service haproxy: no port 443")

    cfg = cm["data"]["haproxy.cfg"]
    check_haproxy_cfg(cfg, replicas, s.get("serviceName"), http_port, tls_target, hc, hvols)
    return cfg


def check_haproxy_cfg(cfg, replicas, service, port, tls_port, hc, hvols):
    lines = [" ".join(ln.split("#", 1)[0].split()) for ln in cfg.splitlines()]
    lines = [ln for ln in lines if ln]

    def has(pattern, what):
        if not any(re.fullmatch(pattern, ln) for ln in lines):
            err(f"haproxy.cfg: missing {what}")

    has(r"balance url_param dataset", "'balance url_param dataset'")
    has(r"hash-type consistent( .*)?", "'hash-type consistent'")
    has(r"option httpchk GET /api/health( HTTP/1\.[01])?", "'option httpchk GET /api/health'")
    has(r"http-check expect status 200", "'http-check expect status 200'")
    has(r"timeout tunnel \d+[smhd]?", "'timeout tunnel'")
    has(r"option redispatch( -?\d+)?", "'option redispatch'")
    has(r"retry-on .*\b503\b.*", "'retry-on ... 503' (a draining pod's answer, retried elsewhere)")
    has(r"retries 2", "'retries 2'")
    has(r"http-request set-header X-Forwarded-For %\[src\]|option forwardfor.*", "X-Forwarded-For")
    has(r"default-server .*\bresolvers \S+.*", "default-server ... resolvers")
    has(r"default-server .*\binit-addr last,libc,none\b.*", "default-server ... init-addr last,libc,none")
    has(r"default-server .*\bcheck\b.*", "default-server ... check")
    res = [ln.split()[1] for ln in lines if ln.startswith("resolvers ")]
    for ln in lines:
        mm = re.match(r"default-server .*\bresolvers (\S+)", ln)
        if mm and mm.group(1) not in res:
            err(f"haproxy.cfg: resolvers {mm.group(1)} has no section")
    if re.search(r"%\{[^}]*\}r|%r\b|%HU\b|%HQ\b", cfg):
        err("haproxy.cfg: the log format logs the query string (%r/%HU/%HQ); it can hold ?token=")
    if not any(ln.startswith("log-format ") for ln in lines):
        err("haproxy.cfg: no log-format (the default HTTP log format logs the query string)")
    if re.search(r"capture request header (authorization|cookie)", cfg, re.I):
        err("haproxy.cfg: captures a header that holds the token")

    servers = [ln for ln in lines if ln.startswith("server ")]
    if len(servers) != replicas:
        err(f"haproxy.cfg: {len(servers)} servers for {replicas} StatefulSet replicas")
    for i in range(replicas or 0):
        want = (rf'server isowave-{i} "isowave-{i}\.{re.escape(service)}\.\$\{{POD_NAMESPACE\}}\.svc\.'
                rf'\$\{{CLUSTER_DOMAIN\}}:{port}"( .*)? id {i + 1}( .*)?')
        if not any(re.fullmatch(want, ln) for ln in servers):
            err(f"haproxy.cfg: no 'server isowave-{i} \"isowave-{i}.{service}.${{POD_NAMESPACE}}.svc."
                f"${{CLUSTER_DOMAIN}}:{port}\" id {i + 1}'")

    binds = [re.fullmatch(r"bind :(\d+) ssl crt (\S+).*", ln) for ln in lines]
    binds = [b for b in binds if b]
    if len(binds) != 1:
        err("haproxy.cfg: expected one 'bind :PORT ssl crt FILE'")
        return
    bport, crt = int(binds[0].group(1)), binds[0].group(2)
    if tls_port is not None and bport != tls_port:
        err(f"haproxy.cfg: TLS bind :{bport} is not Service haproxy's 443 target port {tls_port}")
    m = mount_for(hc, crt)
    v = hvols.get(m["name"]) if m else None
    if not v or "secret" not in v:
        err(f"haproxy.cfg: crt {crt} is not in a mounted Secret")
    else:
        rel = os.path.relpath(crt, m["mountPath"])
        paths = {i["path"] for i in v["secret"].get("items") or []}
        if paths and rel not in paths:
            err(f"haproxy.cfg: the certificate Secret's items do not provide {rel}")


def haproxy_c(cfg):
    """haproxy -c on the configuration with a throwaway certificate and no DNS at start."""
    haproxy = shutil.which("haproxy") or "/usr/sbin/haproxy"
    with tempfile.TemporaryDirectory() as tmp:
        pem = os.path.join(tmp, "isowave.pem")
        r = subprocess.run(["openssl", "req", "-x509", "-newkey", "ec", "-pkeyopt", "ec_paramgen_curve:P-256",
                            "-nodes", "-days", "1", "-subj", "/CN=isowave.test", "-keyout", pem + ".key",
                            "-out", pem], capture_output=True, text=True)
        if r.returncode != 0:
            err(f"openssl: {r.stderr.strip()}")
            return
        text = re.sub(r"crt \S+", f"crt {pem}", cfg)
        text = text.replace("init-addr last,libc,none", "init-addr none")
        path = os.path.join(tmp, "haproxy.cfg")
        with open(path, "w") as f:
            f.write(text)
        env = dict(os.environ, POD_NAMESPACE="isowave-check", CLUSTER_DOMAIN="cluster.local")
        r = subprocess.run([haproxy, "-c", "-f", path], capture_output=True, text=True, env=env, timeout=20)
        out = r.stdout + r.stderr
        expected = (r"could not resolve address", r"has no nameservers configured")
        unexpected = [ln for ln in out.splitlines()
                      if ("[ALERT]" in ln or "[WARNING]" in ln) and not any(re.search(e, ln) for e in expected)]
        if r.returncode != 0 or unexpected:
            err("haproxy -c:\n" + "\n".join(unexpected or out.splitlines()))


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--dir":
        docs = load_dir(sys.argv[2])
    elif len(sys.argv) == 2:
        docs = load_rendered(sys.argv[1])
    else:
        print(__doc__, file=sys.stderr)
        return 2
    check_structure(docs)
    cfg = None
    if not errors:
        try:
            cfg = check_design(docs)
        except (KeyError, TypeError, AttributeError, IndexError) as e:
            err(f"malformed manifest ({type(e).__name__}: {e})")
    if cfg is not None and not errors:
        haproxy_c(cfg)
    for e in errors:
        print(f"deploy/k8s: {e}", file=sys.stderr)
    if errors:
        return 1
    print(f"deploy/k8s: {len(docs)} objects, structure, design and haproxy -c OK")
    return 0


if __name__ == "__main__":
    sys.exit(main())
