# expect: recursive_alias.yaml:\d+: an alias refers to a node that contains it
duration: 10
loop: &loop {self: *loop}
