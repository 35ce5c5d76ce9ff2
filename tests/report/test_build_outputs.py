"""What build_report writes for one output of a report definition, from a real MLflow store:
the held-out table, the notes of outputs without data, the latency tables."""

from __future__ import annotations

import time

from conftest import TrialSpec, log_latency, log_sweep
from mlflow import MlflowClient

from wam import schema
from wam.report.build import Report, build_report
from wam.report.collect import collect_latency, collect_sweep, metric_histories, resolve_sweep
from wam.report.definition import ReportDefinition
from wam.report.index import write_index


def _build(client: MlflowClient, sweep: str, folder, *outputs: str) -> Report:
    """build_report of the sweep `sweep` (experiment exp-<sweep>), Markdown tables only."""
    runs = collect_sweep(client, resolve_sweep(sweep, f"exp-{sweep}"))
    histories = metric_histories(client, runs.trials)
    latency = collect_latency(client, f"exp-{sweep}")
    report = build_report(runs, histories, latency, ReportDefinition(outputs=outputs), folder, formats=("md",))
    write_index(report, runs)
    return report


def test_heldout_table_counts_each_finished_trial_at_its_last_evaluation(store, tmp_path):
    """Two FINISHED seeds whose last held-out errors are 0.3 and 0.4 (0.350 ± 0.050, n=2), a
    RUNNING seed that is left out, and the reference predictors as logged (nn lowest, bold)."""
    client, _, root = store
    refs = {"const": 0.8, "nn": 0.3}
    specs = [
        TrialSpec("vita", "peg_insertion", seed, best=0.5, heldout=[(500, 0.5 + d), (1000, 0.3 + d)], loss=[(1500, 1)])
        for seed, d in ((0, 0.0), (1, 0.1))
    ]
    specs.append(TrialSpec("vita", "peg_insertion", 2, status="RUNNING", heldout=[(500, 0.9)]))
    for spec in specs:
        spec.references = refs
    log_sweep(client, root, "exp-heldout", "heldout", specs)
    _build(client, "heldout", tmp_path, "heldout_table")
    lines = (tmp_path / "heldout.md").read_text().splitlines()
    assert lines[2:5] == [
        "| Task | VITA | ref: const | ref: nn |",  # the registry's label
        "|:---|:---:|:---:|:---:|",
        "| Peg Insertion | 0.350 ± 0.050 <sup>n=2</sup> | 0.800 | **0.300** |",
    ]
    index = (tmp_path / "index.md").read_text()
    title = "Held-out chunk error (val/pos_mm_h)"
    assert lines[0] == f"**{title}**"  # the table's own file keeps its title
    assert f"\n## {title}\n\n| Task |" in index and f"**{title}**\n" not in index  # the index gives it once
    assert "no FINISHED trial logged `val/pos_mm_h_contact`" in index  # the contact table says why it is absent


def test_a_second_heldout_table_gives_the_error_at_the_steps_in_contact(store, tmp_path):
    """Where touch decides: the chunk error at the held-out steps in contact, its own table
    (heldout_contact.*), last evaluation of each FINISHED trial, VITA-VT beside VITA."""
    client, _, root = store
    specs = [
        TrialSpec(v, "peg_insertion", 0, best=0.5, heldout=[(500, 0.5)], heldout_contact=[(250, 0.3), (500, c)])
        for v, c in (("vita", 0.15), ("vita_vt", 0.09))
    ]
    log_sweep(client, root, "exp-heldc", "heldc", specs)
    report = _build(client, "heldc", tmp_path, "heldout_table")
    assert [o.files[0] for o in report.outputs] == ["heldout.md", "heldout_contact.md"]
    lines = (tmp_path / "heldout_contact.md").read_text().splitlines()
    assert lines[0] == "**Held-out chunk error (val/pos_mm_h_contact)**"
    assert lines[4] == "| Peg Insertion | **0.090** <sup>n=1</sup> | 0.150 <sup>n=1</sup> |"
    assert "at each trial's last evaluation, at the steps in contact: mean absolute error" in lines[-2] + lines[-1]


def test_outputs_without_data_leave_a_note_and_the_others_are_written(store, tmp_path):
    """A sweep that logged only the training loss: no ablation study, no success curve, no
    held-out error; each says so in the index, and the training-loss curves are still drawn."""
    client, _, root = store
    log_sweep(client, root, "exp-quiet", "quiet", [TrialSpec("vita", "peg_insertion", 0, best=0.5, loss=[(100, 1.0)])])
    report = _build(client, "quiet", tmp_path, "ablation_figure", "learning_curves", "heldout_table")
    assert [o.title for o in report.outputs] == ["Learning curves: train/loss"]
    assert (tmp_path / "curves_train_loss.png").is_file()
    index = (tmp_path / "index.md").read_text()
    for note in (
        "Ablation figure: no ablation study (every trial's `wam.study` is empty or the main study 'policies').",
        "Learning curves: no run logged `eval/success_rate`.",
        "Learning curves: no run logged `val/pos_mm_h`.",
        "Held-out table: no FINISHED trial logged `val/pos_mm_h` (data.val_fraction = 0?).",
    ):
        assert f"- {note}\n" in index


def test_latency_tables_come_in_the_order_measured(store, tmp_path):
    """Latency measured at 96 px, then at 256 px: one table each, in that order (not as text sorts)."""
    client, _, root = store
    log_sweep(client, root, "exp-latorder", "latorder", [TrialSpec("vita", "peg_insertion", 0, best=0.5)])
    for size in (96, 256):
        log_latency(client, root, "exp-latorder", "vita", 10.0, 0.1, image_size=size)
    report = _build(client, "latorder", tmp_path, "latency_table")
    assert [o.files for o in report.outputs] == [["latency_test_cpu_96px.md"], ["latency_test_cpu_256px.md"]]


def test_table_iii_reports_pytorch_eager_and_never_an_onnxruntime_row_of_the_same_policy(store, tmp_path):
    """`wam latency --runtimes eager,onnxruntime` logs both; the report's Table III is the eager one."""
    client, _, root = store
    log_sweep(client, root, "exp-latrt", "latrt", [TrialSpec("vita", "peg_insertion", 0, best=0.5)])
    log_latency(client, root, "exp-latrt", "vita", 20.0, 0.1)
    time.sleep(0.01)
    log_latency(client, root, "exp-latrt", "vita", 5.0, 0.1, runtime="onnxruntime")  # the later run
    _build(client, "latrt", tmp_path, "latency_table")
    assert "| VITA | 20.00 ± 0.10 | 1.00× | 50.00 | 1.00× |" in (tmp_path / "latency.md").read_text()


def test_the_latest_latency_run_of_a_policy_counts(store, tmp_path):
    """`wam latency` run twice for the same policy, device and image size: the later run is reported."""
    client, _, root = store
    log_sweep(client, root, "exp-latrerun", "latrerun", [TrialSpec("vita", "peg_insertion", 0, best=0.5)])
    for ms in (20.0, 10.0):
        log_latency(client, root, "exp-latrerun", "vita", ms, 0.1)
        time.sleep(0.01)  # the second run starts strictly later
    _build(client, "latrerun", tmp_path, "latency_table")
    text = (tmp_path / "latency.md").read_text()
    assert text.startswith("**Inference efficiency**\n")  # one table: no device or size in its title
    assert "| VITA | 10.00 ± 0.10 | 1.00× | 100.00 | 1.00× |" in text


def test_table_iii_compares_only_policies_timed_side_by_side(store, tmp_path):
    """A sweep's first driver timed three policies; a later part's driver timed one of them again,
    on a slower day. Table III keeps the batch that timed the most policies (the newest among
    equals), never one policy's later time against the others' earlier ones."""
    client, _, root = store
    log_sweep(client, root, "exp-latbatch", "latbatch", [TrialSpec("vita", "peg_insertion", 0, best=0.5)])
    for policy, ms in (("vita", 10.0), ("vita_vt", 11.0), ("dp", 400.0)):
        log_latency(client, root, "exp-latbatch", policy, ms, 0.1, driver="vm:100")
    time.sleep(0.01)
    log_latency(client, root, "exp-latbatch", "vita", 14.0, 0.1, driver="vm:200")
    rows = collect_latency(client, "exp-latbatch").set_index("policy")
    assert sorted(rows.index) == ["dp", "vita", "vita_vt"]
    assert rows.loc["vita", schema.LATENCY_MEAN] == 10.0
    time.sleep(0.01)
    for policy, ms in (("vita", 20.0), ("vita_vt", 22.0), ("dp", 800.0)):
        log_latency(client, root, "exp-latbatch", policy, ms, 0.1, driver="vm:300")
    rows = collect_latency(client, "exp-latbatch").set_index("policy")
    assert list(rows.loc[["vita", "vita_vt", "dp"], schema.LATENCY_MEAN]) == [20.0, 22.0, 800.0]
