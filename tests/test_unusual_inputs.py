"""A corpus of unusual inputs, across every class of input failure and every subcommand: each ends with exit
status 2, one stderr line naming the option or field (and the value, at bounded length), no traceback, before any
simulation, and nothing left behind in the output paths.

Each case is (id, argv, files, word): `argv` and the files' texts may use {tmp} for the test's directory; `files`
maps a name under {tmp} to its text (str) or bytes; `word` must appear in the one line (case-insensitive).
The classes follow the ways a new user's input went wrong: output paths, messages that named nothing, sweep task
lists, YAML ambiguity, numbers never range-checked, unbounded work, and other exits.
"""
import os

import pytest

from drakevs.cli import EXIT_BAD_INPUT, main

INITIAL = "initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.57]\n"
DESIRED = "desired_camera: [0.0, -1.5, 0.0, 0.0, 0.0, -1.57]\n"
MINIMAL = INITIAL + DESIRED
TASK = "{tmp}/task.yaml"
OUT = "{tmp}/out"
RUN = ["run", "--duration", "0.1", "--out", OUT]
SHORT = ["--duration", "0.1"]
BIG = "x" * 100_000
OFF_AXIS_POINTS = "object_points: [[0.6, 0.0, 0.0], [0.7, 0.1, 0.0], [0.5, 0.1, 0.0], [0.5, -0.1, 0.0]]\n"


def _task(extra: str) -> dict:
    return {"task.yaml": MINIMAL + extra}


def _run_file(extra: str, word: str, name: str):
    return (name, RUN + ["--task", TASK], _task(extra), word)


CASES = []

# ---- 1. Output paths: checked and created before the work, for every subcommand that writes.
for cmd, argv in [("run", ["run", "--duration", "0.1"]), ("compare", ["compare", "--methods", "ibvs"] + SHORT),
                  ("report", ["report"] + SHORT), ("diagram", ["diagram"]), ("demo", ["demo"]),
                  ("sweep", ["sweep", "--tasks", "seed1", "--methods", "ibvs", "--quiet"] + SHORT)]:
    files = {"afile": "not a directory\n"}
    CASES += [
        (f"{cmd}-out-existing-file", argv + ["--out", "{tmp}/afile"], files, "existing file"),
        (f"{cmd}-out-below-a-file", argv + ["--out", "{tmp}/afile/sub"], files, "which is a file"),
        (f"{cmd}-out-unwritable", argv + ["--out", "/proc/drakevs-out"], {}, "cannot write"),
        (f"{cmd}-out-empty", argv + ["--out", ""], {}, "--out"),
    ]
CASES += [
    ("run-html-directory", RUN + ["--html", "{tmp}"], {}, "--html"),
    ("run-html-below-a-file", RUN + ["--html", "{tmp}/afile/replay.html"], {"afile": "x\n"}, "--html"),
    ("run-html-empty", RUN + ["--html", ""], {}, "--html"),
    ("run-html-unwritable", RUN + ["--html", "/proc/drakevs/replay.html"], {}, "cannot write"),
    ("run-out-blank", ["run", "--out", "   "] + SHORT, {}, "--out"),
]
# --html never overwrites what the run reads (its task file, a robot file) or writes (--out's files), however spelt.
CASES += [(f"run-html-is-the-task-file-{k}", RUN + ["--task", TASK, "--html", html], _task(""), "is the task file")
          for k, html in enumerate([TASK, "task.yaml", "{tmp}/./task.yaml", "{tmp}/out/../task.yaml"])]
CASES += [(f"run-html-is-the-robot-file-{k}", RUN + ["--robot", "{tmp}/arm.urdf", "--html", html],
           {"arm.urdf": "<robot/>\n"}, "is the robot file") for k, html in enumerate(["{tmp}/arm.urdf", "arm.urdf"])]
CASES += [(f"run-html-is-{name}-of-out{'-relative' if relative else ''}", RUN + ["--html", html], {},
           "one of the run's outputs")
          for name in ("log.csv", "result.json", "setup.json") for relative in (False, True)
          for html in [f"out/./{name}" if relative else f"{OUT}/{name}"]]

# ---- 2. Messages that name the file, the field and the value.
CASES += [
    ("task-file-not-utf8", RUN + ["--task", TASK], {"task.yaml": b"initial_camera: [\xff\xfe]\n"}, "UTF-8"),
    ("task-file-latin1", RUN + ["--task", TASK], {"task.yaml": ("name: caf\u00e9\n" + MINIMAL).encode("latin-1")},
     "UTF-8"),
    ("task-file-is-a-directory", RUN + ["--task", "{tmp}/dir.yaml"], {"dir.yaml/x": "x"}, "directory"),
    ("task-file-missing", RUN + ["--task", "{tmp}/nope.yaml"], {}, "no such file"),
    ("task-file-empty", RUN + ["--task", TASK], {"task.yaml": ""}, "mapping"),
    ("task-file-only-a-comment", RUN + ["--task", TASK], {"task.yaml": "# nothing\n"}, "mapping"),
    ("task-file-a-scalar", RUN + ["--task", TASK], {"task.yaml": "42\n"}, "mapping"),
    ("huge-method-name", RUN + ["--method", BIG], {}, "method"),
    ("huge-robot-name", RUN + ["--robot", BIG], {}, "robot"),
    ("huge-task-name", RUN + ["--task", BIG], {}, "task"),
    ("huge-interaction", RUN + ["--interaction", BIG], {}, "interaction"),
    ("huge-method-in-file", RUN + ["--task", TASK], _task(f"run: {{method: {BIG}}}\n"), "method"),
    ("huge-unknown-field", RUN + ["--task", TASK], _task(f"{BIG}: 1\n"), "line 3"),
    ("long-unknown-field", RUN + ["--task", TASK], _task(f"{'k' * 1000}: 1\n"), "unknown field"),
    ("huge-compare-methods", ["compare", "--methods", BIG, "--out", OUT], {}, "method"),
    ("huge-sweep-methods", ["sweep", "--methods", "ibvs," + BIG, "--out", OUT], {}, "method"),
    ("occluded-point-past-the-end-file", RUN + ["--task", TASK], _task("run: {faults: {occlusions: [[6, 0.0, 1.0]]}}\n"),
     "faults.occlusions[0]: point 6 (0-based)"),
    ("occluded-point-negative-file", RUN + ["--task", TASK], _task("run: {faults: {occlusions: [[-1, 0.0, 1.0]]}}\n"),
     "faults.occlusions[0] point"),
    ("occluded-point-past-the-end-cli", RUN + ["--occlude", "6:0:1"], {}, "point 6 (0-based)"),
    ("occluded-point-negative-cli", RUN + ["--occlude=-1:0:1"], {}, "occlusions[0] point"),
    ("scale-tiny-named", RUN + ["--task", TASK], _task("scale: 1.0e-300\n"), "scale must be at least"),
    ("scale-huge-named", RUN + ["--task", TASK], _task("scale: 1.0e+200\n"), "scale must be at most"),
    ("coincident-points-0-based", RUN + ["--task", TASK],
     _task("object_points: [[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0, 0]]\n"), "points 1 and 3 (0-based)"),
]

# ---- 3. Sweep task lists go through the same reader as task files.
SWEEP = ["sweep", "--methods", "ibvs", "--out", OUT, "--quiet", "--duration", "0.1", "--tasks"]
CASES += [
    ("list-syntax-error", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: [seed1, seed2\n"}, "line 2"),
    ("list-includes-itself", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: [list.yaml]\n"}, "includes itself"),
    ("list-includes-itself-indirectly", SWEEP + ["{tmp}/a.yaml"],
     {"a.yaml": "tasks: [b.yaml]\n", "b.yaml": "tasks: [seed1, a.yaml]\n"}, "includes itself"),
    ("list-python-tag", SWEEP + ["{tmp}/list.yaml"],
     {"list.yaml": "tasks: !!python/object/apply:os.system ['echo pwned']\n"}, "not valid YAML"),
    ("list-python-name-tag", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: [!!python/name:os.system seed1]\n"},
     "not valid YAML"),
    ("list-not-a-list", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: seed1\n"}, "non-empty list"),
    ("list-empty", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: []\n"}, "non-empty list"),
    ("list-entry-not-a-string", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: [seed1, {a: 1}]\n"}, "tasks[1]"),
    ("list-unknown-field", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: [seed1]\nworkers: 3\n"}, "workers"),
    ("list-missing-included-file", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: [gone.yaml]\n"},
     "no such file"),
    ("list-duplicate-key", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: [seed1]\ntasks: [seed2]\n"},
     "duplicate key"),
    ("list-names-a-task-twice", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": "tasks: [seed1, seed1]\n"}, "twice"),
    ("list-bad-task-inside", SWEEP + ["{tmp}/list.yaml"],
     {"list.yaml": "tasks: [t.yaml]\n", "t.yaml": INITIAL}, "desired_camera"),
    ("list-not-utf8", SWEEP + ["{tmp}/list.yaml"], {"list.yaml": b"tasks: [\xc3\x28]\n"}, "UTF-8"),
    ("tasks-random-negative", SWEEP + ["random:-1"], {}, "random"),
    ("tasks-random-not-a-number", SWEEP + ["random:many"], {}, "random:N"),
    ("tasks-random-too-many", SWEEP + ["random:100000000"], {}, "random tasks"),
    ("tasks-random-seed-negative", SWEEP + ["random:2:-5"], {}, "seed"),
    ("tasks-unknown-set", SWEEP + ["everything"], {}, "everything"),
    ("tasks-only-commas", SWEEP + [",,,"], {}, "no task"),
]

# ---- 4. YAML ambiguity: refused, with the line and column.
CASES += [
    _run_file("initial_camera: [0.0, -1.7, 0.0, 0.0, 0.0, -1.5]\n", "duplicate key 'initial_camera'", "dup-top"),
    _run_file("intrinsics: {fx: 900.0, fx: 1000.0}\n", "duplicate key 'fx'", "dup-nested"),
    _run_file("run:\n  gain: 0.5\n  gain: 5.0\n", "line 5", "dup-run-line"),
    _run_file("run: !!python/object:drakevs.config.RunConfig {}\n", "not valid YAML", "python-tag-in-task"),
    _run_file("scale: !!float 1\nname: !custom x\n", "!custom", "custom-tag"),
    _run_file("run:\n\tgain: 0.5\n", "line 4", "tab-indent"),
    ("unclosed-bracket-line-column", RUN + ["--task", TASK], {"task.yaml": "initial_camera: [0, 1\n" + DESIRED},
     "line 2, column"),
    ("bad-indentation", RUN + ["--task", TASK], {"task.yaml": MINIMAL + "run:\n  gain: 0.5\n gain2: 1\n"}, "line"),
    ("yaml-1e3-is-text", RUN + ["--task", TASK], _task("scale: 1e3\n"), "1.0e+3"),
]

# ---- 5. Numbers checked where they enter (files and options share the validator).
CASES += [
    _run_file("run: {reference_point: 6}\n", "reference_point", "reference-point-past-the-end"),
    _run_file("run: {reference_point: -1}\n", "reference_point", "reference-point-negative"),
    _run_file("run: {reference_point: 100000000000000000000000}\n", "reference_point", "reference-point-huge"),
    ("reference-point-cli", RUN + ["--method", "2.5d", "--reference-point", "9"], {}, "reference_point"),
    _run_file("run: {weights: {sigma_d: 1.0e-300}}\n", "sigma_d", "sigma-d-tiny"),
    _run_file("run: {weights: {sigma_r: 1.0e-300}}\n", "sigma_r", "sigma-r-tiny"),
    _run_file("run: {weights: {sigma_q: 1.0e+300}}\n", "sigma_q", "sigma-q-huge"),
    _run_file("run: {weights: {rho: 0.5}}\n", "rho", "rho-half"),
    _run_file("run: {weights: {kc_h_max: 1.0e+300}}\n", "kc_h_max", "kc-h-max-huge"),
    _run_file("run: {weights: {margin_u: 400.0}}\n", "margin_u", "margin-leaves-no-safe-area"),
    _run_file("run: {estimation: {focal_scale: 1.0e-300}}\n", "focal_scale", "focal-scale-tiny-file"),
    ("focal-scale-tiny-cli", RUN + ["--focal-scale", "1e-300"], {}, "focal_scale"),
    ("focal-scale-huge-cli", RUN + ["--focal-scale", "1e300"], {}, "focal_scale"),
    ("depth-scale-tiny-cli", RUN + ["--depth-scale", "1e-300"], {}, "depth_scale"),
    ("depth-scale-inf-cli", RUN + ["--depth-scale", "inf"], {}, "depth_scale"),
    ("principal-offset-huge", RUN + ["--principal-offset", "1e300,0"], {}, "principal_offset"),
    ("principal-offset-nan", RUN + ["--principal-offset", "nan,0"], {}, "principal_offset"),
    _run_file("intrinsics: {width: 18446744073709551617}\n", "intrinsics.width", "width-past-64-bits"),
    _run_file("intrinsics: {height: 1180591620717411303424}\n", "intrinsics.height", "height-past-64-bits"),
    _run_file("intrinsics: {fx: 1.0e-300}\n", "intrinsics.fx", "fx-tiny"),
    _run_file("intrinsics: {fy: 1.0e+300}\n", "intrinsics.fy", "fy-huge"),
    _run_file("intrinsics: {cx: 1.0e+300}\n", "intrinsics.cx", "cx-huge"),
    _run_file("intrinsics: {fx: 10000000000000000000000000000000000000}\n", "intrinsics.fx", "fx-huge-int"),
    _run_file("run: {faults: {latency_steps: 18446744073709551616}}\n", "latency_steps", "latency-past-64-bits"),
    ("latency-past-64-bits-cli", RUN + ["--latency", str(2**64)], {}, "latency_steps"),
    ("seed-past-64-bits-cli", RUN + ["--seed", str(2**64)], {}, "seed"),
    ("seed-negative-cli", RUN + ["--seed", "-1"], {}, "seed"),
    ("pixel-noise-huge-cli", RUN + ["--pixel-noise", "1e300"], {}, "pixel_noise"),
    ("nan-from-negative-cli", RUN + ["--nan-from", "-1"], {}, "nan_from_s"),
    _run_file("run: {faults: {occlusions: [[0, .inf, 1.0]]}}\n", "finite", "occlusion-inf"),
    _run_file("run: {faults: {hand_eye: [0, 0, 0]}}\n", "hand_eye", "hand-eye-short"),
    ("hand-eye-translation-1e308", RUN + ["--hand-eye", "1e308,0,0,0,0,0"], {}, "faults.hand_eye[0]"),
    ("hand-eye-rotation-1e308", RUN + ["--hand-eye", "0,0,0,0,1e308,0"], {}, "faults.hand_eye[4]"),
    _run_file("object_points: [[0, 0, 0], [1.0e+300, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]]\n", "points_O",
              "point-huge"),
    ("pose-row-huge", RUN + ["--task", TASK], {"task.yaml": "initial_camera: [0, -1.7, 1.0e+300, 0, 0, -1.57]\n"
                                               + DESIRED}, "initial_camera[2]"),
    _run_file("placement: [0, 0, 0, 1.0e+30, 0, 0]\n", "placement[3]", "angle-huge"),
    _run_file("target_motion: {linear_velocity: [1.0e+300, 0.0, 0]}\n", "target_motion.linear_velocity[0]",
              "target-speed-1e300"),
    _run_file("target_motion: {linear_velocity: [0, -2.0e+6, 0]}\n", "target_motion.linear_velocity[1]",
              "target-speed-past-the-bound"),
    _run_file("target_motion: {angular_velocity: [0, 0, 1.0e+200]}\n", "target_motion.angular_velocity[2]",
              "target-spin-1e200"),
    # The points are right of the optical axis: all inside the image while the principal point is not (ideal
    # vision runs it; rendered vision cannot render it).
    ("principal-point-outside-rendered", RUN + ["--task", TASK, "--vision", "rendered"],
     _task(OFF_AXIS_POINTS + "intrinsics: {cx: -40.0}\n"), "principal point"),
    ("principal-point-on-the-edge-rendered", RUN + ["--task", TASK, "--vision", "rendered"],
     _task(OFF_AXIS_POINTS + "intrinsics: {cx: -0.5}\n"), "principal point"),
    ("gain-nan", RUN + ["--gain", "nan"], {}, "gain"),
    ("gain-negative-zero", RUN + ["--gain", "-0.0"], {}, "gain"),
]

# Each value of a stability map's grid is checked as its parameter's own option checks it, never truncated.
BAD_GRID_VALUES = {"latency_steps": ("2.7", "-0.9", "1.5", "0.5", "-1", "2000000"), "gain": ("-1", "0"),
                   "depth_scale": ("-1", "0", "1e9"), "focal_scale": ("0", "1e-9"),
                   "pixel_noise_px": ("-1", "1e300"), "hand_eye_angle": ("1e308", "-1e5")}
for param, bad_values in BAD_GRID_VALUES.items():
    other = "gain" if param != "gain" else "depth_scale"
    for value in bad_values:
        for option in ("--grid1", "--grid2"):
            names, grids = ((param, other), (f"0,{value}", "1")) if option == "--grid1" else ((other, param),
                                                                                              ("1", f"0,{value}"))
            if param in ("gain", "depth_scale", "focal_scale"):  # their 0 is itself out of range: a valid first
                grids = tuple(g.replace("0,", "1,") for g in grids)
            CASES.append((f"map-{param}{option}-{value}", ["report", "--duration", "0.1", "--out", OUT, "--map",
                                                           *names, f"--grid1={grids[0]}", f"--grid2={grids[1]}"],
                          {}, f"{option} value"))

# An option that would do nothing without another is refused, naming both; --rate is checked with or without it.
REPORT = ["report", "--duration", "0.1", "--out", OUT]
CASES += [(f"run-{'-'.join(extra).lstrip('-')}-without-meshcat", RUN + extra, {},
           f"{extra[0].split('=')[0]} is only used with --meshcat")
          for extra in (["--keep-open"], ["--rate", "2"], ["--rate", "0"], ["--rate=1"])]
CASES += [(f"run-rate-{rate}{'-meshcat' if meshcat else ''}", RUN + [f"--rate={rate}"] + meshcat, {},
           "--rate must be") for rate in ("-1", "-1e-9", "nan", "inf", "-inf") for meshcat in ([], ["--meshcat"])]
CASES += [(f"report-{'-'.join(extra).lstrip('-')}-without-map", REPORT + extra, {},
           f"{extra[0].split('=')[0]} is only used with --map")
          for extra in (["--grid1", "1,2"], ["--grid2", "0.5"], ["--engine", "batch"], ["--engine", "diagram"],
                        ["--grid1=1", "--grid2=2"])]

# ---- 6. Bounded work: a limit on control steps, the period against the duration.
CASES += [
    _run_file("run: {period: 1.0e-9}\n", "period", "period-nanosecond"),
    ("duration-huge", ["run", "--duration", "1e9", "--out", OUT], {}, "max_control_steps"),
    ("duration-1e300", ["run", "--duration", "1e300", "--out", OUT], {}, "max_control_steps"),
    ("period-longer-than-duration", ["run", "--duration", "0.01", "--period", "0.5", "--out", OUT], {}, "period"),
    ("max-control-steps-zero", RUN + ["--max-control-steps", "0"], {}, "max_control_steps"),
    _run_file("run: {max_control_steps: 1000000000000}\n", "max_control_steps", "max-steps-huge"),
    ("steps-past-a-lowered-limit", ["run", "--duration", "10", "--max-control-steps", "100", "--out", OUT], {},
     "max_control_steps"),
    ("sweep-duration-huge", SWEEP + ["seed1", "--duration", "1e9"], {}, "max_control_steps"),
    ("plant-step-past-half-period", RUN + ["--robot", "iiwa", "--task", TASK],
     _task("run: {plant_time_step: 0.05}\n"), "plant_time_step"),
]

# ---- 7. Other exits: each subcommand's own options.
CASES += [
    ("compare-methods-empty", ["compare", "--methods", "", "--out", OUT], {}, "no method"),
    ("compare-methods-commas", ["compare", "--methods", ",,", "--out", OUT], {}, "no method"),
    ("compare-unknown-method", ["compare", "--methods", "ibvs,magic", "--out", OUT], {}, "magic"),
    ("diagram-max-depth-negative", ["diagram", "--max-depth", "-1", "--out", OUT], {}, "--max-depth"),
    ("diagram-max-depth-text", ["diagram", "--max-depth", "deep", "--out", OUT], {}, "--max-depth"),
    *[(f"diagram-max-depth-{depth}", ["diagram", "--max-depth", str(depth), "--out", OUT], {}, "--max-depth")
      for depth in (2**31, 3_000_000_000, 99_999_999_999, 10**30)],
    ("diagram-takes-no-gain", ["diagram", "--gain", "1", "--out", OUT], {}, "--gain"),
    ("sweep-workers-zero", SWEEP + ["seed1", "--workers", "0"], {}, "--workers"),
    ("sweep-workers-negative", SWEEP + ["seed1", "--workers", "-3"], {}, "--workers"),
    ("sweep-scheduler-unreachable", SWEEP + ["seed1", "--scheduler", "tcp://127.0.0.1:9"], {}, "scheduler"),
    ("sweep-scheduler-garbage", SWEEP + ["seed1", "--scheduler", "not an address"], {}, "scheduler"),
    ("sweep-engine-unknown", SWEEP + ["seed1", "--engine", "warp"], {}, "engine"),
    ("sweep-batch-rendered", SWEEP + ["seed1", "--engine", "batch", "--vision", "rendered"], {}, "batch"),
    ("sweep-other-runs-csv", SWEEP + ["seed1"], {"out/runs.csv": "a,b\n1,2\n"}, "runs.csv"),
    ("report-unknown-method", ["report", "--method", "magic", "--out", OUT], {}, "magic"),
    ("report-bad-task", ["report", "--task", "seed9", "--out", OUT], {}, "seed9"),
    ("demo-unknown-robot", ["demo", "--robot", "ur5", "--out", OUT], {}, "ur5"),
    ("demo-takes-no-method", ["demo", "--method", "ibvs", "--out", OUT], {}, "--method"),
    ("unknown-command", ["frobnicate"], {}, "frobnicate"),
    ("gain-not-a-number", RUN + ["--gain", "fast"], {}, "--gain"),
    ("occlude-two-fields", RUN + ["--occlude", "1:2"], {}, "K:T0:T1"),
    ("hand-eye-two-numbers", RUN + ["--hand-eye", "1,2"], {}, "pose row"),
    ("option-abbreviated", ["sweep", "--task", "seed1", "--out", OUT], {}, "--task"),
    ("run-unknown-vision", RUN + ["--vision", "x-ray"], {}, "x-ray"),
    ("run-unknown-pose", RUN + ["--pose", "telepathy"], {}, "telepathy"),
    ("iiwa-unreachable", RUN + ["--task", TASK, "--robot", "iiwa"],
     {"task.yaml": "initial_camera: [0.0, -60.0, 0.0, 0.0, 0.0, -1.57]\n" + DESIRED}, "unreachable"),
]


def _materialise(tmp_path, argv, files):
    for name, text in files.items():
        path = tmp_path / name
        path.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text.replace("{tmp}", str(tmp_path)))
    return [a.replace("{tmp}", str(tmp_path)) for a in argv]


def _tree(root):
    return sorted(os.path.relpath(os.path.join(d, f), root) for d, _, fs in os.walk(root) for f in fs)


def test_the_corpus_has_at_least_100_cases_and_unique_ids():
    ids = [c[0] for c in CASES]
    assert len(ids) >= 100 and len(set(ids)) == len(ids)


@pytest.mark.parametrize("name,argv,files,word", CASES, ids=[c[0] for c in CASES])
def test_unusual_input_is_handled_cleanly(tmp_path, capsys, monkeypatch, name, argv, files, word):
    monkeypatch.chdir(tmp_path)
    argv = _materialise(tmp_path, argv, files)
    before = _tree(tmp_path)
    code = main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == EXIT_BAD_INPUT, captured.err[-2000:]
    assert len(lines) == 1, captured.err[-2000:]
    assert lines[0].startswith("drakevs: error: ") and "Traceback" not in captured.err
    assert len(lines[0]) < 600, lines[0][:600]
    assert word.lower() in lines[0].lower(), lines[0]
    assert _tree(tmp_path) == before, "files left behind"
    assert not (tmp_path / "out").exists() or (tmp_path / "out" / "runs.csv").exists()


# ---- 8. Finished runs read back (plot, compare with run directories): a damaged run directory is bad input.
DAMAGES = [
    ("result-json-not-json", "result.json", "{\n", "damaged"),
    ("result-json-a-number", "result.json", "3\n", "damaged"),
    ("log-csv-no-pixel-columns", "log.csv", "t,x\n1,2\n", "damaged"),
    ("log-csv-text-cells", "log.csv", None, "damaged"),
    ("setup-json-wrong-shape", "setup.json", '{"task": 3}', "damaged"),
    ("setup-json-not-utf8", "setup.json", b"\xff\xfe", "damaged"),
    ("setup-json-bad-task", "setup.json", None, "coincide"),
    ("log-csv-missing", "log.csv", "", "no finished run"),
    ("log-csv-empty", "log.csv", "", "damaged"),
    ("log-csv-header-only", "log.csv", None, "damaged"),
    ("log-csv-header-and-blank-lines", "log.csv", None, "damaged"),
]


@pytest.fixture(scope="module")
def finished_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("finished") / "run"
    assert main(["run", "--duration", "0.2", "--out", str(out)]) == 0
    return out


@pytest.mark.parametrize("name,file,content,word", DAMAGES, ids=[d[0] for d in DAMAGES])
@pytest.mark.parametrize("command", ["plot", "compare"])
def test_a_damaged_run_directory_is_bad_input(tmp_path, capsys, finished_run, command, name, file, content, word):
    import json
    import shutil
    run = tmp_path / "run"
    shutil.copytree(finished_run, run)
    path = run / file
    if name == "log-csv-missing":
        path.unlink()
    elif name.startswith("log-csv-header"):
        header = path.read_text().splitlines()[0] + "\n"
        path.write_text(header + ("\n\n" if name.endswith("blank-lines") else ""))
    elif name == "log-csv-text-cells":
        path.write_text(path.read_text().replace("0.0", "zero", 1))
    elif name == "setup-json-bad-task":
        setup = json.loads(path.read_text())
        setup["task"]["points_O"][1] = setup["task"]["points_O"][0]
        path.write_text(json.dumps(setup))
    elif isinstance(content, bytes):
        path.write_bytes(content)
    else:
        path.write_text(content)
    before = _tree(tmp_path)
    argv = ["plot", str(run)] if command == "plot" else ["compare", "--methods", f"ibvs,{run}", "--duration", "0.1",
                                                          "--out", str(tmp_path / "out")]
    code = main(argv)
    err = capsys.readouterr().err
    if name == "log-csv-missing":  # not a run directory: not taken for one
        word = "neither a method" if command == "compare" else "no finished run"
    assert code == EXIT_BAD_INPUT, err[-1500:]
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err and word in lines[0], err[-1500:]
    assert _tree(tmp_path) == before
