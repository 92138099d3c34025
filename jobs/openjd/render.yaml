# A raystream render split into independent tasks, then merged: an Open Job Description job template.
#
# Each task renders part I of Parts (by sample range or by tile) to OutDir/part-I.exr; the Merge step joins them
# into OutDir/Image, bit-identical to a single-machine `raystream render SCENE -o Image`. Nothing here is
# specific to one farm: it runs with the OpenJD CLI on one machine, on AWS Deadline Cloud, or on any scheduler
# that reads OpenJD templates.
#
#   openjd run jobs/openjd/render.yaml -p Scene=scenes/conference.toml -p OutDir=out -p Parts=8
#   deadline bundle submit ...   (Deadline Cloud: put this file in a job bundle as template.yaml)
#
# Workers need `raystream` (the RaystreamExe parameter: a name on PATH or a full path) and the scene with its
# meshes at the path given. Parts rendered by different builds refuse to merge, so install one build everywhere.
# A failed task is re-run on its own (the farm's retry, or `openjd run --step Render -tp Part=I`); parts are
# written atomically, so a killed task leaves no half-written part behind. See docs/scale-out.md.
specificationVersion: 'jobtemplate-2023-09'
name: raystream split render
description: Render a scene in Parts independent tasks (by sample range or tile) and merge them exactly.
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
    description: Where the parts (part-I.exr) and the merged image go. Use a fresh directory per job.
  - name: Parts
    type: INT
    default: 8
    minValue: 1
    maxValue: 10000
    description: How many tasks to split the render into.
  - name: Split
    type: STRING
    default: samples
    allowedValues: [samples, tiles]
    description: samples (every task renders every pixel, a share of the samples) or tiles (a rectangle each).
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
          type: INT
          range: "1-{{Param.Parts}}"
    script:
      actions:
        onRun:
          command: bash
          # Values arrive as positional arguments of `bash -c`, so no quoting of {{...}} is involved.
          args:
            - -c
            - |
              set -euo pipefail
              exe=$0 scene=$1 out=$2 part=$3 parts=$4 split=$5
              mkdir -p "$out"
              # RenderOptions is split into words on purpose.
              # shellcheck disable=SC2086
              "$exe" render "$scene" --part "$part/$parts" --split "$split" -o "$out/part-$part.exr" $6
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
              exe=$0 out=$1 parts=$2 image=$3
              files=()
              for i in $(seq 1 "$parts"); do files+=("$out/part-$i.exr"); done
              "$exe" merge "${files[@]}" -o "$out/$image"
            - "{{Param.RaystreamExe}}"
            - "{{Param.OutDir}}"
            - "{{Param.Parts}}"
            - "{{Param.Image}}"
