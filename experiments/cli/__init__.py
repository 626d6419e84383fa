"""stlmission.experiments.cli"""
