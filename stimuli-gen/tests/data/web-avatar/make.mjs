// Turns juno's exported head (stimuli-gen export-gltf) into a textured avatar as modelling
// tools hand them over: a base-colour texture on planar UVs through KHR_texture_transform,
// a skeleton (Neck, and Head above it) the mesh is skinned to, three morph targets renamed
// to other exporters' conventions and two removed.
// Usage (from make.sh): node make.mjs juno.glb source.glb
import { NodeIO } from '@gltf-transform/core';
import { ALL_EXTENSIONS, KHRTextureTransform } from '@gltf-transform/extensions';
import sharp from 'sharp';

const [input, output] = process.argv.slice(2);
const io = new NodeIO().registerExtensions(ALL_EXTENSIONS);
const doc = await io.read(input);
const root = doc.getRoot();
const buffer = root.listBuffers()[0];
const mesh = root.listMeshes()[0];
const prim = mesh.listPrimitives()[0];

// Planar UVs from the front: x and y over the head's bounds, in [0, 1].
const pos = prim.getAttribute('POSITION');
const [min, max] = [pos.getMin([]), pos.getMax([])];
const uv = new Float32Array(pos.getCount() * 2);
const p = [];
for (let i = 0; i < pos.getCount(); i++) {
  pos.getElement(i, p);
  uv[2 * i] = (p[0] - min[0]) / (max[0] - min[0]);
  uv[2 * i + 1] = 1 - (p[1] - min[1]) / (max[1] - min[1]);
}
prim.setAttribute('TEXCOORD_0',
  doc.createAccessor('uv').setType('VEC2').setArray(uv).setBuffer(buffer));

// A 64 × 64 texture, near white so juno's vertex colours still show through (glTF
// multiplies them): warm left to right, cool top to bottom, a darker dot every 8 pixels.
const side = 64;
const rgba = Buffer.alloc(side * side * 4);
for (let y = 0; y < side; y++) {
  for (let x = 0; x < side; x++) {
    const k = 4 * (y * side + x);
    const dot = x % 8 === 4 && y % 8 === 4 ? 40 : 0;
    rgba[k] = 255 - dot;
    rgba[k + 1] = 200 + Math.round((55 * x) / (side - 1)) - dot;
    rgba[k + 2] = 200 + Math.round((55 * y) / (side - 1)) - dot;
    rgba[k + 3] = 255;
  }
}
const png = await sharp(rgba, { raw: { width: side, height: side, channels: 4 } }).png().toBuffer();
const texture = doc.createTexture('skin').setImage(png).setMimeType('image/png');
const transformExt = doc.createExtension(KHRTextureTransform).setRequired(true);
const material = prim.getMaterial() ?? doc.createMaterial('skin');
material.setBaseColorTexture(texture);
material.getBaseColorTextureInfo().setExtension(
  'KHR_texture_transform',
  transformExt.createTransform().setScale([0.5, 1]).setOffset([0.25, 0]),
);
prim.setMaterial(material);

// A skeleton as avatars have: Neck low on the neck and Head where the neck meets the
// skull; a vertex turns with the head by a smoothstep over the neck, so the neck bends and
// its base stays. Inverse bind matrices are the joints' translations undone.
const height = max[1] - min[1];
const neckY = min[1] + 0.3 * height;
const headY = min[1] + 0.55 * height;
const neck = doc.createNode('Neck').setTranslation([0, neckY, 0]);
const head = doc.createNode('Head').setTranslation([0, headY - neckY, 0]);
neck.addChild(head);
const joints = new Uint8Array(pos.getCount() * 4);
const weightsOf = new Float32Array(pos.getCount() * 4);
for (let i = 0; i < pos.getCount(); i++) {
  pos.getElement(i, p);
  const t = Math.min(1, Math.max(0, (p[1] - neckY) / (headY - neckY)));
  const h = t * t * (3 - 2 * t);
  joints.set([0, 1, 0, 0], 4 * i);
  weightsOf.set([1 - h, h, 0, 0], 4 * i);
}
prim.setAttribute('JOINTS_0', doc.createAccessor().setType('VEC4').setArray(joints).setBuffer(buffer));
prim.setAttribute('WEIGHTS_0', doc.createAccessor().setType('VEC4').setArray(weightsOf).setBuffer(buffer));
const inverseBind = new Float32Array(32);
[neckY, headY].forEach((y, k) => {
  inverseBind.set([1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, -y, 0, 1], 16 * k);
});
const skin = doc.createSkin('skeleton').addJoint(neck).addJoint(head).setSkeleton(neck)
  .setInverseBindMatrices(doc.createAccessor().setType('MAT4').setArray(inverseBind).setBuffer(buffer));
const meshNode = root.listNodes().find((n) => n.getMesh() === mesh);
meshNode.setSkin(skin);
root.listScenes()[0].addChild(neck);

// Other exporters' names for three shapes; two shapes the avatar does not have.
const renamed = { eyeBlinkLeft: 'Eye_Blink_L', jawOpen: 'JawOpen', mouthSmileRight: 'mouthSmile_R' };
const removed = new Set(['tongueOut', 'cheekPuff']);
const weights = mesh.getWeights();
const kept = [];
prim.listTargets().forEach((target, k) => {
  const name = target.getName();
  if (removed.has(name)) {
    prim.removeTarget(target);
    target.dispose();
  } else {
    if (renamed[name]) target.setName(renamed[name]);
    kept.push(weights[k] ?? 0);
  }
});
mesh.setWeights(kept);
await io.write(output, doc);
