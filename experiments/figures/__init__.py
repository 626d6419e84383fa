"""stlmission.experiments.figures"""
