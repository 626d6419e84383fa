"""stlmission.compiler"""
