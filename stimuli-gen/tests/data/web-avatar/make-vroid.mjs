// Turns juno's textured, skinned head (make.mjs's output) into an avatar laid out as VRoid
// Studio exports them: ARKit-named targets beside VRoid's own `Fcl_*` shapes, some of the
// ARKit ones empty; nine 2048² textures; a skeleton of a few hundred joints.
//   - `Fcl_EYE_Close_L`: a copy of `eyeBlinkLeft` (two versions of one shape);
//   - `jawOpen` moves no vertex, `Fcl_MTH_A` has what jawOpen had;
//   - `mouthSmileLeft`/`mouthSmileRight` move no vertex, `Fcl_MTH_Joy` is their sum (VRoid's
//     smile is one shape for both corners);
//   - eight more meshes (hair cards behind the head), each with its own 2048² texture and
//     skinned to a chain of hair joints: 4 spine joints and 40 chains of 6, 246 in all.
// Usage (from make.sh): node make-vroid.mjs textured.glb vroid.glb
import { NodeIO } from '@gltf-transform/core';
import { ALL_EXTENSIONS } from '@gltf-transform/extensions';
import sharp from 'sharp';

const [input, output] = process.argv.slice(2);
const io = new NodeIO().registerExtensions(ALL_EXTENSIONS);
const doc = await io.read(input);
const root = doc.getRoot();
const buffer = root.listBuffers()[0];
const mesh = root.listMeshes()[0];
const prim = mesh.listPrimitives()[0];

// The targets. make.mjs renamed three to other exporters' names; VRoid files use ARKit's.
const byName = new Map(prim.listTargets().map((t) => [t.getName(), t]));
for (const [from, to] of [['Eye_Blink_L', 'eyeBlinkLeft'], ['JawOpen', 'jawOpen'], ['mouthSmile_R', 'mouthSmileRight']]) {
  byName.get(from).setName(to);
  byName.set(to, byName.get(from));
  byName.delete(from);
}
const positionsOf = (target) => target.getAttribute('POSITION');
const copyOf = (name, sources) => {
  const first = positionsOf(sources[0]);
  const sum = new Float32Array(first.getCount() * 3);
  const v = [];
  for (const source of sources) {
    const a = positionsOf(source);
    for (let i = 0; i < a.getCount(); i++) {
      a.getElement(i, v);
      for (let k = 0; k < 3; k++) sum[3 * i + k] += v[k];
    }
  }
  const target = doc.createPrimitiveTarget(name).setAttribute(
    'POSITION',
    doc.createAccessor().setType('VEC3').setArray(sum).setBuffer(buffer),
  );
  prim.addTarget(target);
  return target;
};
const emptied = (name) => {
  const a = positionsOf(byName.get(name));
  a.setArray(new Float32Array(a.getCount() * 3));
  const normals = byName.get(name).getAttribute('NORMAL');
  if (normals) normals.setArray(new Float32Array(normals.getCount() * 3));
};
copyOf('Fcl_EYE_Close_L', [byName.get('eyeBlinkLeft')]);
copyOf('Fcl_MTH_A', [byName.get('jawOpen')]);
copyOf('Fcl_MTH_Joy', [byName.get('mouthSmileLeft'), byName.get('mouthSmileRight')]);
for (const name of ['jawOpen', 'mouthSmileLeft', 'mouthSmileRight']) emptied(name);
mesh.setWeights(prim.listTargets().map(() => 0));

// Nine 2048² textures: the face's (replacing make.mjs's 64² one, same pattern scaled) and
// one per hair card, each a different tint so they are told apart in a render.
const side = 2048;
const textureOf = async (name, tint) => {
  const rgba = Buffer.alloc(side * side * 4);
  for (let y = 0; y < side; y++) {
    for (let x = 0; x < side; x++) {
      const k = 4 * (y * side + x);
      const dot = x % 256 > 120 && x % 256 < 136 && y % 256 > 120 && y % 256 < 136 ? 40 : 0;
      rgba[k] = Math.round(tint[0] * (255 - dot));
      rgba[k + 1] = Math.round(tint[1] * (200 + (55 * x) / (side - 1) - dot));
      rgba[k + 2] = Math.round(tint[2] * (200 + (55 * y) / (side - 1) - dot));
      rgba[k + 3] = 255;
    }
  }
  const png = await sharp(rgba, { raw: { width: side, height: side, channels: 4 } }).png().toBuffer();
  return doc.createTexture(name).setImage(png).setMimeType('image/png');
};
const small = prim.getMaterial().getBaseColorTexture();
prim.getMaterial().setBaseColorTexture(await textureOf('face', [1, 1, 1]));
small.dispose();

// The skeleton: Hips → Spine → Chest → UpperChest under make.mjs's Neck, and 40 hair chains
// of 6 under Head, as VRoid's hair bones hang.
const skin = root.listSkins()[0];
const neck = skin.listJoints().find((j) => j.getName() === 'Neck');
const head = skin.listJoints().find((j) => j.getName() === 'Head');
const scene = root.listScenes()[0];
scene.removeChild(neck);
const neckAt = neck.getTranslation();
const hips = doc.createNode('J_Bip_C_Hips').setTranslation([0, neckAt[1] - 0.6, 0]);
let parent = hips;
for (const name of ['J_Bip_C_Spine', 'J_Bip_C_Chest', 'J_Bip_C_UpperChest']) {
  const node = doc.createNode(name).setTranslation([0, 0.15, 0]);
  parent.addChild(node);
  parent = node;
}
neck.setTranslation([0, 0.15, 0]);
parent.addChild(neck);
scene.addChild(hips);
const pos = prim.getAttribute('POSITION');
const [min, max] = [pos.getMin([]), pos.getMax([])];
const hairJoints = [];
for (let chain = 0; chain < 40; chain++) {
  let above = head;
  for (let link = 0; link < 6; link++) {
    const node = doc.createNode(`J_Sec_Hair${link + 1}_${String(chain + 1).padStart(2, '0')}`)
      .setTranslation(link === 0 ? [((chain % 8) - 3.5) * 0.02, 0.05, -0.05] : [0, -0.03, 0]);
    above.addChild(node);
    above = node;
    hairJoints.push(node);
  }
}

// Eight hair cards behind the head (hidden from the front camera by the head itself), each
// skinned to the first link of its chain in one hair skin; a joint's inverse bind matrix is
// its rest translation undone. The head mesh's skin lists the whole skeleton, as VRoid's do.
const worldOf = (node) => {
  const at = [0, 0, 0];
  for (let n = node; n; n = n.getParentNode()) {
    const t = n.getTranslation();
    for (let k = 0; k < 3; k++) at[k] += t[k];
  }
  return at;
};
const undone = (node) => {
  const [x, y, z] = worldOf(node);
  return [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, -x, -y, -z, 1];
};
const cardJoints = [0, 1, 2, 3, 4, 5, 6, 7].map((card) => hairJoints[6 * card]);
const hairSkin = doc.createSkin('hair').setSkeleton(head).setInverseBindMatrices(
  doc.createAccessor().setType('MAT4').setArray(new Float32Array(cardJoints.flatMap(undone))).setBuffer(buffer),
);
cardJoints.forEach((joint) => hairSkin.addJoint(joint));
const width = max[0] - min[0];
const height = max[1] - min[1];
for (let card = 0; card < 8; card++) {
  const x0 = min[0] + (0.2 + (0.6 * card) / 8) * width;
  const x1 = x0 + (0.6 * width) / 8;
  const y0 = min[1] + 0.6 * height;
  const y1 = max[1] - 0.15 * height;
  const z = min[2] + 0.02 * (max[2] - min[2]);
  const accessor = (type, array) => doc.createAccessor().setType(type).setArray(array).setBuffer(buffer);
  const cardPrim = doc.createPrimitive()
    .setAttribute('POSITION', accessor('VEC3', new Float32Array([x0, y0, z, x1, y0, z, x1, y1, z, x0, y1, z])))
    .setAttribute('TEXCOORD_0', accessor('VEC2', new Float32Array([0, 1, 1, 1, 1, 0, 0, 0])))
    .setAttribute('JOINTS_0', accessor('VEC4', new Uint8Array(16).map((_, i) => (i % 4 === 0 ? card : 0))))
    .setAttribute('WEIGHTS_0', accessor('VEC4', new Float32Array(16).map((_, i) => (i % 4 === 0 ? 1 : 0))))
    .setIndices(accessor('SCALAR', new Uint16Array([0, 2, 1, 0, 3, 2])))
    .setMaterial(doc.createMaterial(`hair${card}`)
      .setBaseColorTexture(await textureOf(`hair${card}`, [0.35 + 0.08 * card, 0.25, 0.3])));
  const cardMesh = doc.createMesh(`Hair${card}`).addPrimitive(cardPrim);
  scene.addChild(doc.createNode(`Hair${card}`).setMesh(cardMesh).setSkin(hairSkin));
}
const all = [];
const walk = (node) => { all.push(node); node.listChildren().forEach(walk); };
walk(hips);
const listed = new Set(skin.listJoints());
const inverse = Array.from(skin.getInverseBindMatrices().getArray());
for (const node of all.filter((n) => !listed.has(n))) {
  inverse.push(...undone(node));
  skin.addJoint(node);
}
skin.getInverseBindMatrices().setArray(new Float32Array(inverse));
console.log(`${skin.listJoints().length} joints, ${root.listTextures().length} textures, ${prim.listTargets().length} targets`);
await io.write(output, doc);
