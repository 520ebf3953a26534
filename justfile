# Recipes wrap the plain cargo commands of the README (install just with `cargo install just`).

# The main job on the embedded default scene (until the pipeline lands: the engine benchmark).
default:
    cargo run --release -- bench dem --n 9261 --phi 0.66 --steps 2000

# The test suite, as CI runs it.
test:
    cargo test

bench-dem n="9261" threads="2":
    cargo run --release -- bench dem --n {{n}} --phi 0.66 --steps 2000 --threads {{threads}}

material:
    cargo run --release -- material
