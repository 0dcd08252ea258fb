"""Stages: plain functions ``run(problem, inputs, config) -> StageResult``, one module each."""
