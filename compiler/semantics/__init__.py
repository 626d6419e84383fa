"""stlmission.compiler.semantics"""
