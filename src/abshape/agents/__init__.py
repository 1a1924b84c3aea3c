"""Learners: tabular kernels and engine (Q-learning, active-passive, Delayed Q) and Dueling DQN."""
