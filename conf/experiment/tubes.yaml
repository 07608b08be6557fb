# @package _global_
# The tube comparison (also the default task when no scenario is chosen); its settings are the
# `tubes:` block of config.yaml.
task: tubes
