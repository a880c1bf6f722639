"""vsloco.formulations"""
