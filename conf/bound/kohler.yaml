# kohler bound (THEORY section 3).
name: kohler
eps: null
dt: null
