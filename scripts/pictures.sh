#!/usr/bin/env bash
# Remake every picture of the README and docs/ by its own command, into
# assets/readme/: run after ./scripts/demo.sh (which makes out/bake and out/pool).
# The commands are the ones the README and docs/outputs.md show.
set -euo pipefail
cd "$(dirname "$0")/.."
[ -f out/pool/manifest.json ] || scripts/demo.sh
c=.venv/bin/caustics
py=.venv/bin/python
a=assets/readme
$c export tiles --bake out/bake --out out/tiles
# example_floor.py reads the bake's own set (16-bit PNGs).
$c export tiles --bake out/bake --out out/tiles16 --encoding unorm16
$c render pool --pool out/pool --tiles out/tiles --out out/render
$c render pool --pool out/pool --tiles out/tiles --out out/render_fig8 --preset fig8 --frames 0 --no-video
$c render ocean --bake out/bake --out out/ocean
$c render ocean --bake out/bake --out out/shallow --shallow --tiles 16x16 \
    --camera 6,5,1.2 7,7.5,-2 60 --frames 0 --no-video
$c export web --pool out/pool --tiles out/tiles --out out/web
$py scripts/page_gif.py out/web --out "$a/page.gif" --size 480x270 --degrees 20
$c bake --depth 2.0 --sun 45,135 --frames 16 --out out/bake45
$c pool --bake out/bake45 --size 6x4 --frames 0 --out out/pool45
cp out/render/frame.0000.png "$a/render_pool.png"
cp out/render_fig8/frame.0000.png "$a/render_pool_fig8.png"
cp out/ocean/frame.0000.png "$a/render_ocean.png"
cp out/shallow/frame.0000.png "$a/render_shallow.png"
cp out/bake/contact_sheet.png "$a/contact_sheet.png"
# The floor's north-west quarter, and the unfolded box at a third of its size.
$py - <<'PY'
from PIL import Image
with Image.open("out/pool/floor.0000.png") as floor:
    floor.crop((0, 0, floor.width // 2, floor.height // 2)).save("assets/readme/pool_floor.png")
with Image.open("out/pool45/box.png") as box:
    box.resize((box.width // 3, box.height // 3), Image.LANCZOS).save("assets/readme/pool_box.png")
PY
# mapping_floor.png (docs/engine-integration.md) is the tiles example's own grey
# picture, independent of the tone curve:
$py out/tiles16/example_floor.py out/tiles16 --rows 4 --cols 6 --row0 1000000 --col0 1000000 \
    --exposure 0.35 --out out/mapping_floor.png
$py - <<'PY'
from PIL import Image
with Image.open("out/mapping_floor.png") as image:
    image.resize((image.width // 2, image.height // 2), Image.LANCZOS).save(
        "assets/readme/mapping_floor.png")
PY
echo "pictures: assets/readme/ remade from out/"
