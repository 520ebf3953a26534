# Recipes wrap the plain cargo commands of the README (install just with `cargo install just`).

# The main job: the whole study on the embedded quick scene.
reproduce-all pipeline="":
    cargo run --release -- reproduce-all {{pipeline}}

# The test suite, as CI runs it.
test:
    cargo test

run pipeline:
    cargo run --release -- run {{pipeline}}

status pipeline="pipelines/quick.toml":
    cargo run --release -- status {{pipeline}}

plan pipeline="pipelines/paper.toml":
    cargo run --release -- plan {{pipeline}}

# The prepared packing is kept in target/bench-dem, so a rerun times the steps only.
bench-dem n="9261" threads="2":
    cargo run --release -- bench dem --n {{n}} --phi 0.66 --steps 2000 --threads {{threads}} --cache target/bench-dem

bench-observables n="9261":
    cargo run --release -- bench observables --n {{n}}

material:
    cargo run --release -- material

# The figures and the report page (report/index.html), with the accuracy bench's results.
report pipeline="pipelines/quick.toml":
    cargo run --release -- report {{pipeline}} --out report --accuracy bench-accuracy

# The whole sweep took 47 minutes here; its plot is kept as snapshots/bench-accuracy.svg.
bench-accuracy budget="50":
    cargo run --release -- bench accuracy --budget {{budget}} --out bench-accuracy
    cp bench-accuracy/accuracy.svg snapshots/bench-accuracy.svg

bench-stability shear_steps="1000000" energy_steps="100000":
    cargo run --release -- bench stability --shear-steps {{shear_steps}} --energy-steps {{energy_steps}}

# The missing stages as Slurm job arrays (submit with bash jobs/submit.sh).
slurm pipeline="pipelines/paper.toml" out="jobs":
    cargo run --release -- plan {{pipeline}} --emit slurm --out {{out}}
