"""Distributed DDPG for USV formations: trainer, TorchScript actors and evaluator.

The modules here never import rclpy: the policy nodes import :mod:`usv_policy.actor` and
:mod:`usv_policy.rollout` so that they act exactly like the offline evaluator.
"""
