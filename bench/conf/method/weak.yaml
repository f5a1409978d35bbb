_target_: methods.weak.Weak
