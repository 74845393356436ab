"""Baselines the thesis compares MOPRL with (section 4, Appendix A): flat PPO,
SPECTRL-style and DiRL-style controllers on the same worlds, PPO and budgets."""
