// Decoder of the compact point payload (sane/payload.py), for both the annotation tool and the review page:
// gzip( "SANEPTS2" | uint32 N | float32 scale, ox, oy, oz | per axis x, y, z: low bytes * N, high bytes * N of
// zigzag(q[i] - q[i-1]) (16-bit wrapped) | uint8 intensity * N ); payloads stored earlier are "SANEPTS1"
// (int16 xyz * N rows). Returns {count, positions (Float32Array xyz), intensity (Uint8Array)}.

const MAGIC = "SANEPTS2";
const MAGIC_V1 = "SANEPTS1";
const HEADER_BYTES = 28; // 8 magic + uint32 N + float32 scale + float32 origin x, y, z

export async function gunzip(buffer) {
  const stream = new Blob([buffer]).stream().pipeThrough(new DecompressionStream("gzip"));
  return new Response(stream).arrayBuffer();
}

// A store may have sent the payload with Content-Encoding: gzip (an S3 object saved with it: the browser then
// inflates it on the way in), so the bytes come either way: gzip members start 1f 8b, the payload "SANE".
function isGzip(buffer) {
  const head = new Uint8Array(buffer, 0, Math.min(2, buffer.byteLength));
  return head.length === 2 && head[0] === 0x1f && head[1] === 0x8b;
}

export async function decodePayload(buffer) {
  const raw = isGzip(buffer) ? await gunzip(buffer) : buffer;
  if (raw.byteLength < HEADER_BYTES) throw new Error("point payload header is truncated");
  const magic = new TextDecoder().decode(new Uint8Array(raw, 0, 8));
  if (magic !== MAGIC && magic !== MAGIC_V1) throw new Error(`point payload magic is ${magic}, expected ${MAGIC}`);
  const dv = new DataView(raw);
  const n = dv.getUint32(8, true);
  const scale = dv.getFloat32(12, true);
  const origin = [dv.getFloat32(16, true), dv.getFloat32(20, true), dv.getFloat32(24, true)];
  if (raw.byteLength !== HEADER_BYTES + 7 * n) throw new Error("point payload size does not match its header");
  const intensity = new Uint8Array(raw, HEADER_BYTES + 6 * n, n);
  const positions = new Float32Array(3 * n);
  if (magic === MAGIC_V1) {
    const q = new Int16Array(raw, HEADER_BYTES, 3 * n);
    for (let i = 0; i < 3 * n; i++) positions[i] = q[i] * scale + origin[i % 3];
    return { count: n, positions, intensity };
  }
  const bytes = new Uint8Array(raw, HEADER_BYTES, 6 * n);
  for (let a = 0; a < 3; a++) {
    const lo = a * 2 * n, hi = lo + n, o = origin[a];
    let q = 0;
    for (let i = 0; i < n; i++) {
      const z = bytes[lo + i] | (bytes[hi + i] << 8);
      q = ((q + ((z >>> 1) ^ -(z & 1))) << 16) >> 16; // the running sum, wrapped to int16 as it was encoded
      positions[3 * i + a] = q * scale + o;
    }
  }
  return { count: n, positions, intensity };
}
