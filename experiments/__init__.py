"""stlmission.experiments"""
