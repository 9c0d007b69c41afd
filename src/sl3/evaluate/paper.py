"""The paper's reported figures (Sharma et al. 2022, real ALFRED, ResNet image observations), shown beside
ours in the report. They are references, not like-for-like: our observation channel is symbolic."""

from __future__ import annotations

# Table 2a: online subtask success rate (%)
TABLE_2A: dict[str, dict[str, float]] = {
    "(SL)^3 (10%)": {"Avg": 50, "Clean": 56, "Cool": 75, "Heat": 74, "Pick": 50, "Put": 48, "Slice": 54,
                     "Toggle": 32, "GoTo": 13},
    "(SL)^3 (100%)": {"Avg": 53, "Clean": 68, "Cool": 82, "Heat": 75, "Pick": 50, "Put": 45, "Slice": 55,
                      "Toggle": 32, "GoTo": 15},
    "seq2seq": {"Avg": 25, "Clean": 16, "Cool": 33, "Heat": 64, "Pick": 20, "Put": 15, "Slice": 25,
                "Toggle": 13, "GoTo": 14},
    "seq2seq2seq": {"Avg": 39, "Clean": 15, "Cool": 69, "Heat": 58, "Pick": 29, "Put": 42, "Slice": 50,
                    "Toggle": 32, "GoTo": 15},
}
# Table 2b: end-to-end task success rate (%)
TABLE_2B: dict[str, float] = {
    "(SL)^3 (10%)": 0.0,
    "(SL)^3+planner (10%)": 40.4,
    "seq2seq": 0.0,
    "seq2seq2seq": 0.0,
    "(SL)^3+HLSM (10%)": 16.1,
    "HLSM": 17.2,
}
# Table 3: offline subtask accuracy (%), average
TABLE_3: dict[str, float] = {
    "(SL)^3 (10%)": 56,
    "(SL)^3 (100%)": 58,
    "(SL)^3 (ground-truth alignments)": 65,
    "no-pretrain": 49,
    "no-latent": 52,
}
HMM_INIT_ACCURACY = 87.9  # Appendix B, action-level accuracy on ALFRED train
