_target_: methods.para.Para
f: null
