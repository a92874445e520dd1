// Decoder of the compact point payload (sane/payload.py), for both the annotation tool and the review page:
// gzip( "SANEPTS1" | uint32 N | float32 scale, ox, oy, oz | int16 xyz * N | uint8 intensity * N ).
// Returns {count, positions (Float32Array xyz), intensity (Uint8Array)}.

const MAGIC = "SANEPTS1";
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
  if (magic !== MAGIC) throw new Error(`point payload magic is ${magic}, expected ${MAGIC}`);
  const dv = new DataView(raw);
  const n = dv.getUint32(8, true);
  const scale = dv.getFloat32(12, true);
  const ox = dv.getFloat32(16, true), oy = dv.getFloat32(20, true), oz = dv.getFloat32(24, true);
  if (raw.byteLength !== HEADER_BYTES + 7 * n) throw new Error("point payload size does not match its header");
  const q = new Int16Array(raw, HEADER_BYTES, 3 * n);
  const intensity = new Uint8Array(raw, HEADER_BYTES + 6 * n, n);
  const positions = new Float32Array(3 * n);
  for (let i = 0; i < n; i++) {
    positions[3 * i] = q[3 * i] * scale + ox;
    positions[3 * i + 1] = q[3 * i + 1] * scale + oy;
    positions[3 * i + 2] = q[3 * i + 2] * scale + oz;
  }
  return { count: n, positions, intensity };
}
