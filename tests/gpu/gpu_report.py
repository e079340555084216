#!/usr/bin/python3
"""Builds report.md and gpu.json in OUT from what tests/gpu/run.sh has written so far (OUT/steps.txt and the logs),
so that a run cut short still leaves a report of what it did. run.sh calls it after every step.

  gpu_report.py OUT STAGE [LOGS]   (LOGS: default OUT/logs)
Standard library only.
"""
import json
import os
import re
import sys

TARGETS_MS = {("foot256", 3, "1920x1080", "0", "f32"): (1000 / 60, "≥ 60 fps"),
              ("foot256", 1, "1920x1080", "0", "f32"): (1000 / 200, "≥ 200 fps")}
NCU_METRICS = ("Duration", "Compute (SM) Throughput", "Memory Throughput", "Achieved Occupancy",
               "Theoretical Occupancy", "Registers Per Thread", "Block Limit Registers", "Waves Per SM",
               "Local Memory Spilling Requests", "Elapsed Cycles", "L1/TEX Hit Rate", "L2 Hit Rate")


def read(path, default=""):
    try:
        with open(path, errors="replace") as f:
            return f.read()
    except OSError:
        return default


def load_json(path, default):
    try:
        with open(path) as f:
            return json.load(f)
    except (OSError, ValueError):
        return default


def steps_of(out):
    rows = []
    for line in read(os.path.join(out, "steps.txt")).splitlines()[1:]:
        parts = line.split("\t")
        if len(parts) >= 3:
            rows.append({"step": parts[0], "seconds": parts[1], "exit": parts[2], "note": parts[3] if len(parts) > 3 else ""})
    return rows


def gtest_summary(path, log_path):
    j = load_json(path, None)
    if j is None:
        return None
    # This gtest puts no skip message in its JSON: the reason is the test's own "skipped: ..." line in the log.
    reason = next((l.strip() for l in read(log_path).splitlines() if "skipped: " in l), "")
    tests = [t for s in j.get("testsuites", []) for t in s.get("testsuite", [])]
    failed = [f"{t.get('classname')}.{t.get('name')}" for t in tests if t.get("failures")]
    skipped = [f"{t.get('classname')}.{t.get('name')}" for t in tests if t.get("result") == "SKIPPED"]
    return {"tests": len(tests), "failures": len(failed), "skipped": len(skipped), "failed": failed,
            "first_skip_reason": reason}


def sanitizer_summary(logs):
    out = {}
    for tool in ("memcheck", "racecheck", "initcheck"):
        text = read(os.path.join(logs, tool + ".log"))
        if not text:
            continue
        m = re.findall(r"(?:ERROR|RACECHECK) SUMMARY: .*", text)
        out[tool] = m[-3:] if m else [text.strip().splitlines()[-1] if text.strip() else "(empty log)"]
    return out


def ncu_summary(logs):
    text = read(os.path.join(logs, "ncu_details.txt")) or read(os.path.join(logs, "ncu.log"))
    lines = []
    for line in text.splitlines():
        s = line.strip()
        if "render_band" in s and ("(" in s or "Context" in s):
            lines.append(s)
        elif any(s.startswith(m) for m in NCU_METRICS):
            lines.append(re.sub(r"\s{2,}", "  ", s))
    errors = [l.strip() for l in read(os.path.join(logs, "ncu.log")).splitlines()
              if "ERR" in l or "==ERROR==" in l or "==WARNING==" in l]
    return lines[:80], errors[:5]


def resource_usage(logs, stage):
    env = read(os.path.join(logs, "env.log"))
    lines = [l.strip() for l in env.splitlines() if "REG:" in l or ("Function" in l and "render_band" in l)]
    if lines:
        return "cuobjdump --dump-resource-usage (on the GPU machine)", lines
    ptxas = [l.strip() for l in read(os.path.join(stage, "ptxas.txt")).splitlines() if l.strip()]
    return "ptxas --resource-usage (at staging; cuobjdump gave nothing)", ptxas


def bench_rows(logs):
    rows = []
    for line in read(os.path.join(logs, "bench.jsonl")).splitlines():
        try:
            rows.append(json.loads(line))
        except ValueError:
            pass
    return rows


def fmt(v, spec=".2f"):
    return format(v, spec) if isinstance(v, (int, float)) else "–"


def main():
    out, stage = sys.argv[1], sys.argv[2]
    logs = sys.argv[3] if len(sys.argv) > 3 else os.path.join(out, "logs")
    steps = steps_of(out)
    env = read(os.path.join(logs, "env.log"))
    gpu_line = next((l for l in env.splitlines() if re.search(r"(H100|H200|A100|NVIDIA).*, *\d+ *MiB", l)), "")
    os_name = next((l.split("=", 1)[1].strip('"') for l in env.splitlines() if l.startswith("PRETTY_NAME=")), "")
    stage_info = load_json(os.path.join(stage, "stage.json"), {})
    backends = load_json(os.path.join(logs, "backends.json"), [])
    cuda = next((b for b in backends if b.get("name") == "cuda"), {})
    parity = gtest_summary(os.path.join(logs, "parity.json"), os.path.join(logs, "parity.log"))
    each = [l.split() for l in read(os.path.join(logs, "parity_each.log")).splitlines() if len(l.split()) == 2]
    parity_lines = [l for l in read(os.path.join(logs, "parity.log")).splitlines() if l.startswith("parity ")]
    fmad_log = read(os.path.join(logs, "fmad.log"))
    sanitizers = sanitizer_summary(logs)
    ncu_lines, ncu_errors = ncu_summary(logs)
    usage_source, usage = resource_usage(logs, stage)
    bench = bench_rows(logs)
    serve = load_json(os.path.join(logs, "serve.json"), {})
    skipped = [s for s in steps if s["exit"] == "skip"]
    failed = [s for s in steps if s["exit"] not in ("0", "skip")]

    targets = []
    for r in bench:
        key = (r.get("dataset"), r.get("degree"), r.get("size"), r.get("level"), r.get("precision"))
        if r.get("backend") == "cuda" and r.get("kind") == "target" and key in TARGETS_MS:
            limit, label = TARGETS_MS[key]
            targets.append({"config": key, "median_ms": r.get("median_ms"), "p10_ms": r.get("p10_ms"),
                            "p90_ms": r.get("p90_ms"), "target_ms": limit, "target": label,
                            "met": isinstance(r.get("median_ms"), (int, float)) and r["median_ms"] <= limit,
                            "error": r.get("error")})

    gpu = {"device": cuda.get("device") or cuda.get("why", ""), "gpu": gpu_line, "os": os_name, "stage": stage_info,
           "steps": steps, "skipped": [s["step"] for s in skipped], "failed": [s["step"] for s in failed],
           "parity": parity, "parity_each": each, "parity_lines": parity_lines, "sanitizers": sanitizers,
           "bench": bench, "targets": targets, "ncu": ncu_lines, "ncu_errors": ncu_errors,
           "resource_usage": {"source": usage_source, "lines": usage}, "serve": serve, "backends": backends}
    with open(os.path.join(out, "gpu.json"), "w") as f:
        json.dump(gpu, f, indent=1)

    md = ["# GPU report (tests/gpu/run.sh --prebuilt)", ""]
    md += [f"- Device: {gpu['device'] or 'unknown'}", f"- nvidia-smi: {gpu_line or '–'}", f"- OS: {os_name or '–'}",
           f"- Binaries: commit {stage_info.get('commit', '?')}, {stage_info.get('arch', '?')}, "
           f"{stage_info.get('flags', '')}; {stage_info.get('nvcc', '')}", ""]
    md += ["## Steps", "", "| step | seconds | exit | note |", "|---|---|---|---|"]
    md += [f"| {s['step']} | {s['seconds']} | {s['exit']} | {s['note']} |" for s in steps]
    md += ["", f"Skipped: {', '.join(s['step'] + ' (' + s['note'] + ')' for s in skipped) or 'nothing'}.",
           f"Failed: {', '.join(s['step'] for s in failed) or 'nothing'}.", ""]
    md += ["## Parity with the CPU backend", ""]
    if parity:
        md.append(f"One process: {parity['tests']} tests, {parity['failures']} failures, {parity['skipped']} skipped"
                  + (f" (first reason: {parity['first_skip_reason'].strip()})" if parity["skipped"] else "") + ".")
        md += [f"- failed: {t}" for t in parity["failed"]]
    else:
        md.append("One process: no result (see the steps).")
    if each:
        bad = [t for t, rc in each if rc != "0"]
        md += ["", f"Each test alone: {len(each)} run, {len(bad)} not passed: " + (", ".join(f"{t} ({rc})" for t, rc in each
                                                                                      if rc != "0")[:3000] or "none")]
    if fmad_log:
        summary = [l.strip() for l in re.findall(r"\[  (?:PASSED|FAILED|SKIPPED) *\] \d+ tests?.*", fmad_log)]
        md += ["", "With --fmad=false: " + ("; ".join(summary) or "no result")]
    md += ["", "```"] + parity_lines[:80] + ["```", ""]
    md += ["## compute-sanitizer", ""] + ([f"- {t}: {'; '.join(v)}" for t, v in sanitizers.items()] or ["- no result"])
    md += ["", "## Frames (render only; median over the frames, p10–p90)", ""]
    for t in targets:
        e = t.get("error") or {}
        md.append(f"- **{t['config'][0]}, degree {t['config'][1]}, {t['config'][2]}, float: {fmt(t['median_ms'])} ms "
                  f"(p10–p90 {fmt(t['p10_ms'])}–{fmt(t['p90_ms'])}) against {fmt(t['target_ms'])} ms ({t['target']}): "
                  f"{'met' if t['met'] else 'missed'}**; depth against the CPU in double: median "
                  f"{fmt(e.get('median_voxels'), '.2g')}, p99 {fmt(e.get('p99_voxels'), '.2g')}, max "
                  f"{fmt(e.get('max_voxels'), '.2g')} voxel, {e.get('holes', '–')} holes, "
                  f"{e.get('false_hits', '–')} false hits over {e.get('compared', '–')} pixels")
    md += ["", "| backend | kind | dataset | degree | size | level | precision | median ms | p10–p90 | fps | first frame ms | "
           "resident / f32 volume |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in bench:
        if r.get("kind") == "throughput":
            md.append(f"| {r.get('backend')} | {r.get('frames_in_flight')} in flight | {r.get('dataset')} | {r.get('degree')} | "
                      f"{r.get('size')} | {r.get('level')} | {r.get('precision')} | latency {fmt(r.get('latency_median_ms'))} | "
                      f"p90 {fmt(r.get('latency_p90_ms'))} | {fmt(r.get('throughput_fps'), '.1f')} | – | "
                      f"{fmt(r.get('resident_over_f32_volume'))} |")
        else:
            md.append(f"| {r.get('backend')} | {r.get('kind')} | {r.get('dataset')} | {r.get('degree')} | {r.get('size')} | "
                      f"{r.get('level')} | {r.get('precision')} | {fmt(r.get('median_ms'))} | {fmt(r.get('p10_ms'))}–"
                      f"{fmt(r.get('p90_ms'))} | {fmt(r.get('fps'), '.1f')} | {fmt(r.get('first_frame_ms'), '.1f')} | "
                      f"{fmt(r.get('resident_over_f32_volume'))} |")
    md += ["", "## The service: 1080p stills end to end", "", "```", json.dumps(serve, indent=1), "```", ""]
    md += ["## Nsight Compute: render_band, 1080p, float, degree 3", "", "```"] + ncu_lines + ncu_errors + ["```", ""]
    md += [f"## Registers, stack and spills per kernel ({usage_source})", "", "```"] + usage[:60] + ["```", ""]
    with open(os.path.join(out, "report.md"), "w") as f:
        f.write("\n".join(md))


if __name__ == "__main__":
    main()
