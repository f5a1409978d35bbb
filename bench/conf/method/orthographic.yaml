_target_: methods.orthographic.Orthographic
