_target_: methods.symmetric.Symmetric
