// A Foxglove WebSocket client this project did not write (@foxglove/ws-protocol over `ws`):
// subscribes to every channel the server advertises and prints each message as a JSON line
// {topic, log_time, message} on stdout. Ends when the server closes, or after MAX_S seconds.
// usage: node client.cjs ws://127.0.0.1:PORT MAX_S
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [url, maxS] = [process.argv[2], Number(process.argv[3] || "60")];
const decoder = new TextDecoder();
const topics = new Map();

function connect(attempt) {
  // foxglove-sdk's server speaks foxglove.sdk.v1 (the same messages as foxglove.websocket.v1)
  const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL, "foxglove.sdk.v1"]);
  ws.on("error", (err) => {
    if (attempt < 100) setTimeout(() => connect(attempt + 1), 100);  // the server is starting
    else { console.error(`cannot connect: ${err.message}`); process.exit(2); }
  });
  ws.on("open", () => {
    const client = new FoxgloveClient({ ws });
    client.on("advertise", (channels) => {
      for (const ch of channels) {
        if (ch.encoding !== "json") continue;
        const sub = client.subscribe(ch.id);
        topics.set(sub, ch.topic);
        console.error(`subscribed ${ch.topic} (schema ${ch.schemaName})`);
      }
    });
    client.on("message", ({ subscriptionId, timestamp, data }) => {
      const message = JSON.parse(decoder.decode(data));
      const line = { topic: topics.get(subscriptionId), log_time: timestamp.toString(), message };
      process.stdout.write(JSON.stringify(line) + "\n");
    });
    // no process.exit here: it would cut short what stdout has not written to the pipe yet
    client.on("close", () => clearTimeout(deadline));
  });
}

const deadline = setTimeout(() => process.stdout.end(() => process.exit(0)), maxS * 1000);
connect(0);
