"""``mhstp bench``: ratio targets, the references and the online entries on a tiny input.

No timing is asserted: the checks are the arithmetic of ratios and verdicts, that every
entry returns positive samples, and what the command prints.
"""

import json
import math

import numpy as np
import pytest

from mhstp_ros.cli import bench
from mhstp_ros.evaluation import benchmarks as rec


def test_ratio_and_verdict():
    assert bench.ratio(0.5, 1.0, 0.05) == pytest.approx(10.0)
    assert bench.ratio(0.2, 1000.0, 50.0) == pytest.approx(4.0)      # seconds vs ms
    assert math.isnan(bench.ratio(1.0, 1.0, 0.0))
    assert bench.verdict(1.0, 1.0) == 'PASS' and bench.verdict(1.01, 1.0) == 'MISS'
    assert bench.verdict(float('nan'), 1.0) == 'MISS'
    assert bench.verdict(5.0, None) == ''


def test_ratio_target_is_the_target_in_development_reference_units():
    b = bench.Benchmark('x', lambda ctx: [], 's', 0.5, reference='ref.dense', ms_per_unit=1e3)
    assert b.ratio_target == pytest.approx(500.0 / bench.DEV_REFERENCE_MS['ref.dense'])
    assert bench.Benchmark('y', lambda ctx: [], 'ms', None, reference='ref.frame') \
        .ratio_target is None
    assert bench.Benchmark('z', lambda ctx: [], 'ms', 1.0).ratio_target is None
    # a machine slower as a whole (figure and reference alike) gets the same verdict
    ref = bench.DEV_REFERENCE_MS['ref.frame']
    fast = bench.Benchmark('w', lambda ctx: [], 'ms/frame', 0.2, reference='ref.frame')
    for slowdown in (1.0, 1.9, 0.6):
        r = bench.ratio(0.15 * slowdown, 1.0, ref * slowdown)
        assert bench.verdict(r, fast.ratio_target) == 'PASS'
        r = bench.ratio(0.25 * slowdown, 1.0, ref * slowdown)
        assert bench.verdict(r, fast.ratio_target) == 'MISS'


def test_every_targeted_entry_has_a_reference():
    registry = bench.load_registry()
    assert {'online.stage2.decision', f'online.core.{rec.BODIES}'} <= set(registry)
    for b in registry.values():
        assert b.reference in bench.REFERENCES, b.name
        if b.target is not None:
            assert b.ratio_target > 0, b.name


def test_naive_reference_is_the_thesis_update_rule():
    """SYNTHETIC (labelled): one joint still, then gone; the MHI decays by 1 per frame."""
    pos = np.full((6, 20, 3), np.nan)
    pos[:, 0] = [0.0, 0.0, 0.0]
    pos[:, 1] = [1.0, 1.0, 1.0]
    pos[3:, 1] = np.nan                                  # joint 1 leaves after frame 2
    m = rec.naive_mhstp_frames(pos, cells=2, segments=1, delay=10)
    assert m.shape == (1, 8)
    assert m[0, 0] == 10 and m[0, 7] == 7 and m[0, 1:7].sum() == 0


def test_cpu_model_names_the_cores():
    assert 'cores' in bench.cpu_model()


def test_bench_cli_prints_references_ratios_and_the_cpu(tmp_path, capsys):
    from mhstp_ros.cli.main import main
    out = tmp_path / 'b.json'
    assert main(['bench', '--dataset', 'synthetic', '--sequences', '2', '--repeats', '1',
                 '--only', 'mhstp.batch.10', '--json', str(out)]) == 0
    text = capsys.readouterr().out
    assert 'cpu: ' in text and 'reference ref.frame:' in text and 'x ref' in text
    assert 'wall time' in text
    (r,) = json.loads(out.read_text())['results']
    assert r['ratio'] == pytest.approx(r['median'] / r['reference_ms'])
    assert r['result'] == bench.verdict(r['ratio'], r['ratio_target'])
    assert r['p99'] >= r['median']


@pytest.mark.dataset
def test_online_entries_run_on_a_tiny_real_input(datasets):
    ctx = bench.BenchContext(spec=f'kard:{datasets / "KARD"}', max_sequences=36, repeats=1)
    push = rec.bench_push(ctx)
    assert push and all(v > 0 for v in push)
    decisions = rec.bench_stage2_decision(ctx)
    assert all(v > 0 for v in decisions)
    (core,) = rec.bench_core_bodies(ctx, seconds=1.0)
    assert 0 < core < math.inf


def test_window_entries_run_on_synthetic_sequences():
    ctx = bench.BenchContext(spec='synthetic', max_sequences=3, repeats=1)
    registry = bench.load_registry()
    for name in ('online.windows.batch', 'online.windows.stream'):
        values = registry[name].run(ctx)
        assert values and all(0 < v < math.inf for v in values), name
