"""`jointdiag bench --transfer --quick`: the transfer benchmark end to end, small."""

import json


def test_transfer_quick_writes_a_table_per_condition(cli, tmp_path):
    proc = cli("bench", "--transfer", "--quick", "--out", tmp_path, check_rc=0)
    assert "bench --transfer --quick done" in proc.stdout
    md = (tmp_path / "transfer-quick" / "transfer.md").read_text()
    for joints in (1, 3):
        for where in ("inside", "outside"):
            assert f"## {joints} joint(s), target arms {where} the training ranges" in md
    rows = json.loads((tmp_path / "transfer-quick" / "transfer.json").read_text())["rows"]
    assert {(r["joints"], r["where"]) for r in rows} == {(j, w) for j in (1, 3) for w in ("inside", "outside")}
    for r in rows:
        c = r["calibrated"]
        assert 0 <= c["accuracy"] <= 1 and 0 <= c["network_accuracy"] <= 1 and c["windows"] > 0
        assert set(c["recall"]) <= {f"F{i}" for i in range(1, 11)} and c["localised"] is not None
        assert r["normal_runs"]["runs"] >= 1 and 0 <= r["normal_runs"]["window_fpr"] <= 1
        assert set(r["novel"]) == {"sensor gain 0.5", "actuator gain 0.5", "sensor noise bursts 0.5 rad",
                                   "actuator dead zone 2 N m"}
        assert all(0 <= v["unknown"] <= v["fault"] <= v["runs"] == 1 for v in r["novel"].values())
        assert all(sum(v["verdicts"].values()) == 1 and v["top_wrong"] <= v["fault"] - v["unknown"] - (v["kin"] or 0)
                   for v in r["novel"].values())
        assert r["novel"]["sensor gain 0.5"]["kin"] in (0, 1) and r["novel"]["sensor noise bursts 0.5 rad"]["kin"] is None
        assert len(r["onset"]["delays_s"]) + r["onset"]["missed"] == 9  # one run of each fault
        assert r["calibration_s"] >= 120  # 5 normal runs of 30 s
