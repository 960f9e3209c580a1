import numpy as np
import pandas as pd

from crnsim.reproduce import mean_ci, turn_flags
from crnsim.scenario import Scenario


def test_turn_flags_on_a_synthetic_trace():
    # Target 0 turns in CPI 5 (|Δv| = 6 m/CPI, large); target 1 turns in CPI 3 (1 m/CPI).
    cpis = np.arange(12)
    v0 = np.where(cpis < 5, 1.0, 7.0)
    v1 = np.where(cpis < 3, 2.0, 3.0)
    truth = pd.concat(
        [
            pd.DataFrame({"cpi": cpis, "target_id": 0, "x": 0.0, "y": 0.0, "vx": v0, "vy": 0.0}),
            pd.DataFrame({"cpi": cpis, "target_id": 1, "x": 0.0, "y": 0.0, "vx": v1, "vy": 0.0}),
        ]
    )
    meas = pd.DataFrame(
        {"cpi": [6, 6, 4], "node": [0, 1, 2], "target_id": [0, 0, 1], "zx": 0.0, "zy": 0.0,
         "variance": 1.0}
    )  # fmt: skip
    tracks = pd.DataFrame(
        {
            "cpi": [8, 20, 4],
            "node": [0, 1, 2],
            "target_id": [0, 0, 1],
            "x": 0.0, "y": 0.0, "vx": 0.0, "vy": 0.0,
            "innovation": [6.0, 9.0, 1.0],
        }
    )  # fmt: skip
    got = turn_flags({"truth": truth, "measurements": meas, "node_tracks": tracks},
                     Scenario(n_cpi=30))  # fmt: skip
    got = got.sort_values(["target_id", "node"], ignore_index=True)
    # Node 0 flags 3 CPIs after the turn; node 1 only 15 CPIs after (outside the window of
    # 10); node 2's innovation stays under d_I = 5.
    assert got[["target_id", "node", "cpi"]].values.tolist() == [[0, 0, 5], [0, 1, 5], [1, 2, 3]]
    assert got["flagged"].tolist() == [True, False, False]
    assert got["big"].tolist() == [True, True, False]
    np.testing.assert_allclose(got["dv"], [6.0, 6.0, 1.0])


def test_mean_ci_by_hand():
    # Mean 2, sd 1, n = 3: half-width t(0.975, 2) · 1/√3 = 4.3027 · 0.5774 = 2.4841.
    mean, lo, hi = mean_ci(np.array([[1.0], [2.0], [3.0]]))
    np.testing.assert_allclose(mean, [2.0])
    np.testing.assert_allclose(hi - mean, [2.4841], atol=1e-4)
    np.testing.assert_allclose(mean - lo, hi - mean)


def test_turn_claim_verdict_follows_the_data():
    from crnsim.claims import evaluate_claims

    def verdict(flagged, big):
        table = pd.DataFrame({"dv": 1.0, "big": big, "flagged": flagged})
        claims = evaluate_claims({"turn_flags": table}, 15, 20.0, 0.2)
        row = claims[claims["claim"].str.contains("every track of run 0")]
        assert len(row) == 1
        return row["verdict"].iloc[0]

    assert verdict([True] * 10, [False] * 10) == "holds"
    assert verdict([True] * 3 + [False] * 7, [True] * 3 + [False] * 7) == "partly"
    assert verdict([True] * 2 + [False] * 8, [False] * 10) == "does not hold"
