# The paper's two other cooperative VMAS tasks on this 2-core CPU: MAPPO vs C-MAPPO (default
# coalition layouts), cpu preset (180k frames a run), 3 seeds: 12 runs, two at a time.
name: cpu-discovery-passage
experiment: cpu
tasks: [vmas/discovery, vmas/passage]
algorithms: [mappo]
variants: [none, c]
seeds: [0, 1, 2]
checkpoint_interval: 30000
resources: {num_cpus: 1, num_gpus: 0}
