"""stlmission.experiments.risk"""
