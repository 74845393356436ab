"""Learning: subtask policies with PPO, their estimation, and run directories.

Only the training and control code imports torch; :mod:`moprl.learning.store`
(reading and writing run manifests) does not.
"""
