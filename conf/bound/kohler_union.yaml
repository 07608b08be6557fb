# kohler_union bound (THEORY section 3).
name: kohler_union
eps: null
dt: null
