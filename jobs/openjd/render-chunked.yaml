# A raystream render split into Parts parts, several parts per task, then merged: an Open Job Description job
# template with the TASK_CHUNKING extension (AWS Deadline Cloud supports it; openjd-cli 0.8 runs it).
#
# The job of render.yaml, except that each task renders a chunk of consecutive parts (PartsPerTask of them) in one
# raystream run, which loads the scene and builds the BVH once for all of them and writes them as one part file,
# OutDir/part-A-B.exr for parts A to B (OpenJD passes the chunk as the range expression "A-B", which `--part`
# takes as it is). Use it when a part is short next to the scene load and BVH build (docs/scale-out.md).
#
#   openjd run jobs/openjd/render-chunked.yaml -p Scene=scenes/conference.toml -p OutDir=out -p Parts=32 \
#     -p PartsPerTask=8
#
# The Merge step joins every OutDir/part-*.exr. Stale parts of an earlier job in OutDir make it refuse (they
# overlap these, or belong to another render); they can never give a wrong image. Use a fresh OutDir per job.
specificationVersion: 'jobtemplate-2023-09'
extensions:
  - TASK_CHUNKING
name: raystream split render (chunked)
description: Render a scene in Parts parts, PartsPerTask per task (one scene load each), and merge them exactly.
parameterDefinitions:
  - name: Scene
    type: PATH
    objectType: FILE
    dataFlow: IN
    description: The scene file (.toml or .obj); its meshes must be reachable from every worker.
  - name: OutDir
    type: PATH
    objectType: DIRECTORY
    dataFlow: OUT
    description: Where the parts (part-A-B.exr) and the merged image go. Use a fresh directory per job.
  - name: Parts
    type: INT
    default: 32
    minValue: 1
    maxValue: 10000
    description: How many parts to split the render into.
  - name: PartsPerTask
    type: INT
    default: 4
    minValue: 1
    description: How many consecutive parts one task renders, loading the scene once.
  - name: Split
    type: STRING
    default: samples
    allowedValues: [samples, tiles]
    description: samples (every part renders every pixel, a share of the samples) or tiles (a rectangle each).
  - name: Image
    type: STRING
    default: image.exr
    minLength: 1
    description: File name of the merged image inside OutDir (.exr or .png).
  - name: RenderOptions
    type: STRING
    default: ""
    description: Extra options for every task's render, the same for all (e.g. "--spp 16 --width 1280"); split on spaces.
  - name: RaystreamExe
    type: STRING
    default: raystream
    minLength: 1
    description: The raystream program on the workers.
steps:
  - name: Render
    parameterSpace:
      taskParameterDefinitions:
        - name: Part
          type: CHUNK[INT]
          range: "1-{{Param.Parts}}"
          chunks:
            defaultTaskCount: "{{Param.PartsPerTask}}"
            rangeConstraint: CONTIGUOUS
    script:
      actions:
        onRun:
          command: bash
          args:
            - -c
            - |
              set -euo pipefail
              exe=$0 scene=$1 out=$2 chunk=$3 parts=$4 split=$5
              mkdir -p "$out"
              # shellcheck disable=SC2086  # RenderOptions is split into words on purpose
              "$exe" render "$scene" --part "$chunk/$parts" --split "$split" -o "$out/part-$chunk.exr" $6
            - "{{Param.RaystreamExe}}"
            - "{{Param.Scene}}"
            - "{{Param.OutDir}}"
            - "{{Task.Param.Part}}"
            - "{{Param.Parts}}"
            - "{{Param.Split}}"
            - "{{Param.RenderOptions}}"
  - name: Merge
    dependencies:
      - dependsOn: Render
    script:
      actions:
        onRun:
          command: bash
          args:
            - -c
            - |
              set -euo pipefail
              exe=$0 out=$1 image=$2
              "$exe" merge "$out"/part-*.exr -o "$out/$image"
            - "{{Param.RaystreamExe}}"
            - "{{Param.OutDir}}"
            - "{{Param.Image}}"
