"""scripts/rl_start_curve.py: the learning curve from the RL start over runs' learner-K.csv."""
import pathlib
import subprocess
import sys

SCRIPT = pathlib.Path(__file__).resolve().parents[2] / "scripts" / "rl_start_curve.py"
HEADER = "episode,start_x,start_y,start_yaw,return,steps,end,r_max,sigma,sigma_e,wall_s\n"


def write_run(d, learners):
    d.mkdir()
    for k, rows in enumerate(learners):
        lines = [f"{i},0,0,0,{ret},10,{end},0,0.1,0.05,1\n" for i, (ret, end) in enumerate(rows)]
        (d / f"learner-{k}.csv").write_text(HEADER + "".join(lines))


def test_reads_every_per_round_th_row_and_counts_goals(tmp_path):
    # Two rounds' slot-0 rows per block; the other slot's rows (odd episodes) must be skipped.
    a = [(-10, "time_limit"), (99, "goal"), (-8, "time_limit"), (99, "goal"), (-2, "goal"), (99, "goal"), (-1, "goal"), (99, "goal")]
    b = [(-12, "time_limit"), (99, "goal"), (-10, "time_limit"), (99, "goal"), (-4, "goal"), (99, "goal"), (-3, "time_limit"), (99, "goal")]
    write_run(tmp_path / "r1", [a])
    write_run(tmp_path / "r2", [b])
    out = subprocess.run(
        [sys.executable, str(SCRIPT), str(tmp_path / "r1"), str(tmp_path / "r2"), "--per-round", "2", "--block", "2"],
        check=True, capture_output=True, text=True,
    ).stdout.splitlines()
    assert out[0].startswith("2 learners")
    # Block 1: learner means -9 and -11 -> -10, no goal; block 2: -1.5 and -3.5 -> -2.5, 3 goals of 4.
    assert out[1].split(" | ")[0:2] == ["1-2", "-10.00"] and out[1].endswith("0/4")
    assert out[2].split(" | ")[0:2] == ["3-4", "-2.50"] and out[2].endswith("3/4")


def test_a_folder_without_learner_files_is_named(tmp_path):
    (tmp_path / "empty").mkdir()
    r = subprocess.run([sys.executable, str(SCRIPT), str(tmp_path / "empty")], capture_output=True, text=True)
    assert r.returncode != 0 and "empty: no learner-K.csv files" in r.stderr
